"""python-control interop: the mill both ways, delays exact (never Padé)."""

import numpy as np
import pytest

from mpmkit.errors import ModelError
from mpmkit.models import Element, from_control, to_control, to_control_ss

control = pytest.importorskip("control")


def _close(G, H, rtol):
    assert G.shape == H.shape
    for i, j, e in G:
        f = H[i, j]
        assert (e is None) == (f is None), (i, j)
        if e is not None:
            np.testing.assert_allclose([f.k, f.alpha, f.theta], [e.k, e.alpha, e.theta], rtol=rtol)


def test_continuous_round_trip_carries_the_delays_beside_the_tf(mill):
    sys = to_control(mill, continuous=True)
    assert sys.dt == 0 and sys.noutputs == 3 and sys.ninputs == 3
    assert list(sys.input_labels) == mill.input_names
    np.testing.assert_array_equal(sys.delays[0], [0.011, 0.0639, 0.011])
    # one formula two ways: round-off (assert_allclose's default rtol 1e-7)
    np.testing.assert_allclose(sys(2j)[0, 0] * np.exp(-2j * 0.011), mill.G.freqresp(2.0)[0, 0, 0])
    back = from_control(sys)
    assert back == mill.G


def test_discrete_round_trip_keeps_every_delay_and_fraction(mill):
    sysd = to_control(mill)
    assert sysd.dt == mill.sample_time
    # θ_11 = 0.011 h = 3.96 samples: z^{-(d+1)} with d = 3, and the fraction in b1
    den = np.trim_zeros(np.asarray(sysd.den[0][0], float), "f")
    assert den.size == 3 + 3 and np.all(den[2:] == 0)
    # back from the ZOH coefficients: α = −ln a / T amplifies round-off by 1/(α T) (up to
    # 2e3 on the mill), θ's fraction from b1/b0 likewise: ~1e-12; 1e-6 with margin. The
    # forward map of those elements is round-off only: 1e-9
    _close(mill.G, from_control(sysd), rtol=1e-6)
    again = to_control(from_control(sysd), ts=mill.sample_time)
    for i in range(3):
        for j in range(3):
            np.testing.assert_allclose(again.num[i][j], sysd.num[i][j], rtol=1e-9, atol=0)


def test_discrete_step_response_equals_mpmkit(mill):
    n = 400
    u = np.ones(n)
    own = mill.G.channel_outputs(np.column_stack([u, u, u]), mill.sample_time)
    sysd = to_control(mill)
    t = np.arange(n) * mill.sample_time
    for i in range(3):
        for j in range(3):
            y = control.forced_response(sysd[i, j], T=t, U=u).outputs
            # python-control's tf simulation (its own realisation) vs our filter: round-off
            # of 400-step recursions through a slow pole, ~1e-12 of the size: 1e-9
            np.testing.assert_allclose(y, own[i, j], rtol=0, atol=1e-9 * np.abs(own[i, j]).max())
    ss = to_control_ss(mill)
    y = control.forced_response(ss, T=t, U=np.vstack([u, 0 * u, 0 * u])).outputs
    ref = mill.G.realize(mill.sample_time).simulate(np.column_stack([u, 0 * u, 0 * u]))
    # the same A, B, C, D simulated by python-control and by us: round-off on O(1) outputs
    np.testing.assert_allclose(y.T, ref, rtol=0, atol=1e-12)


def test_a_pade_delay_is_refused_not_guessed():
    num, den = control.pade(0.5, 2)
    sys = control.tf([2.0], [1.0, 0.5]) * control.tf(num, den)
    with pytest.raises(ModelError, match="not a first-order element"):
        from_control(sys)
    g = from_control(control.tf([2.0], [1.0, 0.5]), delays=[[0.5]])
    assert g[0, 0] == Element(2.0, 0.5, 0.5)
