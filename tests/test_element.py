"""Elements and matrices: discrete responses equal closed forms (SPEC §2: exact ZOH)."""

import math

import numpy as np
import pytest

from mpmkit.errors import ModelError
from mpmkit.models import Element, TransferMatrix, mill

TS = 10.0 / 3600.0

# (k, α, θ): the paper's forms, a near-integrator, a pure integrator, fractional and whole
# sample delays (θ/ts = 3.96, 23.004, 5.0292, 0, 7.0)
CASES = [
    (-2.4e-4, 0.5882, 0.011),
    (-5.99e-4, 1.353, 0.0639),
    (-2.4e-4 * 1.31, 0.5882 * 1.18, 0.011 * 1.27),
    (7.15e-3, 1e-6, 0.0),
    (0.774, 0.0, 0.0137),
    (2.0, 3.0, 7 * TS),
]


def rel_err(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


def step_closed_form(k, alpha, theta, t):
    """y(t) = k/α (1 − e^{−α(t−θ)}) for t ≥ θ; k (t − θ) for an integrator."""
    tt = np.maximum(t - theta, 0.0)
    if alpha == 0:
        return k * tt
    return -k / alpha * np.expm1(-alpha * tt)  # expm1: exact for the near-integrators


def zoh_closed_form(k, alpha, theta, omega):
    """ZOH equivalent (1 − z⁻¹)·Z{step(nT)} summed in closed form, at z = e^{jωT}."""
    z = np.exp(1j * omega * TS)
    x = 1.0 / z
    m = math.floor(theta / TS + 1e-12) + 1  # first sample strictly after the delay
    if abs(theta / TS - round(theta / TS)) < 1e-9:
        m = round(theta / TS) + 1
    if alpha == 0:
        # Σ_{n≥m} k (nT − θ) x^n
        s = k * TS * x**m * (m - (m - 1) * x) / (1 - x) ** 2 - k * theta * x**m / (1 - x)
    else:
        # Σ_{n≥m} (x^n − c a^{n−m} x^n) with c = e^{−α(mT−θ)}, over a common denominator;
        # 1 − c and a − c written with expm1 so that α = 1e-6 keeps full precision
        a = math.exp(-alpha * TS)
        lead = m * TS - theta
        c = math.exp(-alpha * lead)
        one_minus_c = -math.expm1(-alpha * lead)
        a_minus_c = c * math.expm1(-alpha * (TS - lead))
        s = k / alpha * x**m * (one_minus_c - x * a_minus_c) / ((1 - x) * (1 - a * x))
    return (1 - x) * s


@pytest.mark.parametrize(("k", "alpha", "theta"), CASES)
def test_discrete_step_response_equals_closed_form(k, alpha, theta):
    e = Element(k, alpha, theta)
    n = np.arange(2000)
    y = e.discretize(TS).simulate(np.ones(n.size))
    assert rel_err(y, step_closed_form(k, alpha, theta, n * TS)) < 1e-9
    assert rel_err(e.step(n * TS), step_closed_form(k, alpha, theta, n * TS)) < 1e-12


@pytest.mark.parametrize(("k", "alpha", "theta"), CASES)
def test_discrete_frequency_response_equals_zoh_closed_form(k, alpha, theta):
    omega = np.logspace(-2, math.log10(0.99 * math.pi / TS), 200)
    d = Element(k, alpha, theta).discretize(TS)
    assert rel_err(d.freqresp(omega), zoh_closed_form(k, alpha, theta, omega)) < 1e-9


@pytest.mark.parametrize(("k", "alpha", "theta"), CASES)
def test_continuous_frequency_response_equals_formula(k, alpha, theta):
    omega = np.logspace(-3, 3, 100)
    g = Element(k, alpha, theta).freqresp(omega)
    mag = abs(k) / np.sqrt(omega**2 + alpha**2)
    assert rel_err(np.abs(g), mag) < 1e-12
    # the phase of e^{-jωθ}/(jω+α) is −ωθ − atan2(ω, α); compare as unit phasors
    phase = -omega * theta - np.arctan2(omega, alpha) + (math.pi if k < 0 else 0.0)
    assert np.max(np.abs(g / np.abs(g) - np.exp(1j * phase))) < 1e-9


def test_alternative_forms_are_the_same_element():
    assert Element.fotd(2.0, 0.5, 0.1) == Element(4.0, 2.0, 0.1)
    assert Element.integrator(3.0, 0.2) == Element(3.0, 0.0, 0.2)
    assert Element.fotd(2.0, 0.5).static_gain == pytest.approx(2.0)


def test_matrix_realisation_matches_every_element():
    G = mill().G
    ss = G.realize(TS)
    omega = np.logspace(-2, 3, 60)
    H = ss.freqresp(omega)
    for i, j, e in G:
        assert rel_err(H[i, j], e.discretize(TS).freqresp(omega)) < 1e-8
    # step on each input separately: every output equals its closed form
    n = 600
    for j in range(3):
        u = np.zeros((n, 3))
        u[:, j] = 1.0
        y = ss.simulate(u)
        for i in range(3):
            e = G[i, j]
            assert (
                rel_err(y[:, i], step_closed_form(e.k, e.alpha, e.theta, np.arange(n) * TS)) < 1e-9
            )


def test_realisation_shares_delay_lines():
    ss = mill().G.realize(TS)
    # delay lines: CFF needs 4 taps (θ = 3.96 samples), MFO 24 (23.004), SFW 4; 9 elements
    assert ss.n_states == 4 + 24 + 4 + 9


def test_channel_outputs_equal_state_space_contributions():
    G = mill().G
    ss = G.realize(TS)
    rng = np.random.default_rng(3)
    u = rng.standard_normal((500, 3))
    yc = G.channel_outputs(u, TS)
    x = np.zeros(ss.n_states)
    ref = np.empty_like(yc)
    for n in range(u.shape[0]):
        ref[:, :, n] = ss.C_channel @ x
        x = ss.A @ x + ss.B @ u[n]
    assert np.max(np.abs(yc - ref)) < 1e-12 * np.max(np.abs(ref))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"k": 0.0}, "k=0"),
        ({"k": 1.0, "theta": -0.1}, "theta=-0.1"),
        ({"k": 1.0, "alpha": -1.0}, "alpha=-1.0"),
        ({"k": float("nan")}, "k=nan"),
        ({"k": 1.0, "alpha": float("inf")}, "alpha=inf"),
    ],
)
def test_invalid_element_values_are_named(kwargs, message):
    with pytest.raises(ModelError, match=message):
        Element(**kwargs)


def test_ragged_matrix_is_rejected():
    with pytest.raises(ModelError, match="row 1"):
        TransferMatrix([[Element(1.0)], [Element(1.0), Element(2.0)]])
