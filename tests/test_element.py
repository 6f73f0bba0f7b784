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
    if abs(theta / TS - round(theta / TS)) < 1e-9:  # a whole number of samples up to round-off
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
    # closed forms against the code, round-off only: the recursion's 2,000 steps (and
    # near-integrators' cancellation, α = 1e-6) leave ~1e-12 relative: 1e-9; the sampled
    # continuous step is a formula, 1e-12
    assert rel_err(y, step_closed_form(k, alpha, theta, n * TS)) < 1e-9
    assert rel_err(e.step(n * TS), step_closed_form(k, alpha, theta, n * TS)) < 1e-12


@pytest.mark.parametrize(("k", "alpha", "theta"), CASES)
def test_discrete_frequency_response_equals_zoh_closed_form(k, alpha, theta):
    omega = np.logspace(-2, math.log10(0.99 * math.pi / TS), 200)
    d = Element(k, alpha, theta).discretize(TS)
    # two closed forms, round-off amplified by the (1 − x)² and (1 − a x) cancellations at
    # low ω and slow poles (~1e-11): 1e-9
    assert rel_err(d.freqresp(omega), zoh_closed_form(k, alpha, theta, omega)) < 1e-9


@pytest.mark.parametrize(("k", "alpha", "theta"), CASES)
def test_continuous_frequency_response_equals_formula(k, alpha, theta):
    omega = np.logspace(-3, 3, 100)
    g = Element(k, alpha, theta).freqresp(omega)
    mag = abs(k) / np.sqrt(omega**2 + alpha**2)
    assert rel_err(np.abs(g), mag) < 1e-12  # a formula: round-off
    # the phase of e^{-jωθ}/(jω+α) is −ωθ − atan2(ω, α); compare as unit phasors
    phase = -omega * theta - np.arctan2(omega, alpha) + (math.pi if k < 0 else 0.0)
    # phases up to ωθ = 1e3 rad: round-off of a large argument, eps·1e3·… ~1e-12: 1e-9
    assert np.max(np.abs(g / np.abs(g) - np.exp(1j * phase))) < 1e-9


def test_alternative_forms_are_the_same_element():
    assert Element.fotd(2.0, 0.5, 0.1) == Element(4.0, 2.0, 0.1)
    assert Element.integrator(3.0, 0.2) == Element(3.0, 0.0, 0.2)
    assert Element.fotd(2.0, 0.5).static_gain == pytest.approx(2.0, rel=1e-12)  # round-off


def test_matrix_realisation_matches_every_element():
    G = mill().G
    ss = G.realize(TS)
    omega = np.logspace(-2, 3, 60)
    H = ss.freqresp(omega)
    # the realisation's response is a linear solve on 41 states (LAPACK: its rounding
    # varies with the kernel, ~1e-12 here, conditioning of (e^{jωT} I − A) included): 1e-8;
    # the step recursions as above, 1e-9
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
    # the same recursions two ways (filters vs A x + B u): round-off over 500 steps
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


# -- sums of elements -------------------------------------------------------------------
#: An inverse response: a fast positive part and a slower negative one, delays apart.
_FAST = Element.fotd(1.5, 2.0, 1.0)
_SLOW = Element.fotd(-4.0, 12.0, 3.0)


def test_a_sum_of_elements_steps_as_the_sum_of_its_parts_closed_forms():
    from mpmkit.models import SumElement, TransferMatrix

    g = SumElement([_FAST, _SLOW])
    t = np.arange(0, 80) * 1.0
    # closed form of each part: K (1 − e^{−(t−θ)/τ}) after its delay
    want = sum(
        K * np.where(t > th, 1 - np.exp(-(t - th) / tau), 0.0)
        for K, tau, th in ((1.5, 2.0, 1.0), (-4.0, 12.0, 3.0))
    )
    # closed form vs three implementations on O(1) values: round-off (~1e-15), 1e-12
    np.testing.assert_allclose(g.step(t), want, atol=1e-12)
    u = np.ones(80)
    np.testing.assert_allclose(g.discretize(1.0).filter(u), want, atol=1e-12)
    ss = TransferMatrix([[g]]).realize(1.0)
    np.testing.assert_allclose(ss.simulate(u[:, None])[:, 0], want, atol=1e-12)
    assert g.static_gain == pytest.approx(-2.5, rel=1e-12)  # a sum of ratios: round-off
    assert g.reference == 1 and g.alpha == pytest.approx(1 / 12, rel=1e-12) and g.theta == 1.0


def test_a_mismatched_sum_is_the_model_on_another_time_scale():
    from mpmkit.models import SumElement

    g = SumElement([_FAST, _SLOW])
    rho, lam, dth = 1.3, 0.6, 0.7  # α_p = λ α_ref
    p = g.mismatched(rho, lam * g.alpha, dth)
    w = np.array([0.01, 0.1, 1.0, 3.0])
    # Σ ρ k_r e^{−jω(θ_r + Δθ)}/(jω + λ α_r), written out
    want = sum(
        rho * (K / tau) * np.exp(-1j * w * (th + dth)) / (1j * w + lam / tau)
        for K, tau, th in ((1.5, 2.0, 1.0), (-4.0, 12.0, 3.0))
    )
    # formulas on O(1) values: round-off
    np.testing.assert_allclose(p.freqresp(w), want, rtol=1e-12)
    assert p.static_gain / g.static_gain == pytest.approx(rho / lam, rel=1e-12)
    assert p.time_constant / g.time_constant == pytest.approx(1 / lam, rel=1e-12)
    assert p.theta - g.theta == pytest.approx(dth, rel=1e-12)
    # a scenario's scaling moves every part alike
    assert g.scaled(gain=rho, pole=lam, delay_shift=dth) == p


def test_a_sum_needs_two_first_order_parts():
    from mpmkit.models import SumElement

    with pytest.raises(ModelError, match="at least two parts"):
        SumElement([_FAST])
    with pytest.raises(ModelError, match="not a first-order Element"):
        SumElement([_FAST, SumElement([_FAST, _SLOW])])


def test_a_sum_is_written_and_read_back_as_one_table_per_part(tmp_path):
    from mpmkit.models import SumElement, load_model, model_to_toml

    model = mill()
    g = SumElement([_FAST.scaled(gain=1e-3), _SLOW.scaled(gain=1e-3)], reference=0)
    model = model.with_G(model.G.map(lambda i, j, e: g if (i, j) == (0, 0) else e))
    path = tmp_path / "sum.toml"
    path.write_text(model_to_toml(model), encoding="utf-8")
    spec = load_model(path)
    assert spec.model.G[0, 0] == g  # both parts, and the reference not the slowest
    assert spec.forms["PSE/CFF"] == "k+k"
    text = path.read_text(encoding="utf-8").replace("reference = true", "reference = 1")
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ModelError, match="reference = 1 must be true or false"):
        load_model(path)


def test_a_sum_refuses_what_would_make_its_ratios_meaningless():
    from mpmkit.models import SumElement

    with pytest.raises(ModelError, match="given twice"):
        SumElement([_FAST, _FAST])
    with pytest.raises(ModelError, match="takes it as its reference"):
        SumElement([Element.integrator(1.0), _FAST], reference=1)
    with pytest.raises(ModelError, match="add to 0"):
        SumElement([Element(1.0, 1.0), Element(-2.0, 2.0)])
    with pytest.raises(ModelError, match="not the index"):
        SumElement([_FAST, _SLOW], reference=True)
    # a scenario's pole factor leaves a sum with an integrator reference as it is, as the
    # diagnosis's family does (only the integrator's own pole is estimated)
    lagged = SumElement([Element.integrator(1.0, 1.0), _FAST])
    assert lagged.scaled(pole=3.0) == lagged
    assert lagged.scaled(gain=2.0).static_gain == math.inf


def test_a_copied_element_table_is_an_error_not_a_sum(tmp_path):
    from mpmkit.models import load_model, model_to_toml

    text = model_to_toml(mill())
    block = text[
        text.index("[[element]]") : text.index("[[element]]", text.index("[[element]]") + 1)
    ]
    path = tmp_path / "dup.toml"
    path.write_text(text.replace(block, block + block, 1), encoding="utf-8")
    with pytest.raises(ModelError, match="given twice"):
        load_model(path)


@pytest.mark.parametrize(
    "e",
    [
        Element.fotd(2.0, 8.0, 3.4),  # a fraction of a sample of delay: both taps
        Element.fotd(-0.5, 0.3, 0.0),  # fast pole, no delay
        Element.integrator(0.7, 2.6),  # a = 1
    ],
)
def test_the_vectorised_filter_is_the_reference_recursion(e):
    d = e.discretize(1.0)
    u = np.random.default_rng(3).standard_normal(3000)
    # forward substitution against the loop of `simulate`: the same recursion, the same
    # order of operations but one (b0 u + b1 u₋₁ filtered, not filtered then combined):
    # round-off growing with the integrator's running sum, ~1e-13 of its size here
    want = d.simulate(u)
    np.testing.assert_allclose(d.filter(u), want, rtol=0, atol=1e-11 * (1 + np.abs(want).max()))
    assert d.filter(u[:0]).shape == (0,) and d.filter(u[:1]).tolist() == [0.0]
