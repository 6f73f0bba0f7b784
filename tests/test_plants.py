"""The nonlinear 2013 grinding circuit against the published numbers and balances.

Truth: the steady state check (a) of the project's notes (le Roux et al. 2013, Survey 3,
sump volume held at 5.99 m³, CFF free) and mass balances that hold by construction of the
circuit, not by this code.
"""

import numpy as np
import pytest

from mpmkit.errors import ModelError, SettingsError
from mpmkit.plants import SURVEY3, Mill2013

CHECK_A = {
    "states": (4.789, 4.843, 1.002, 1.797, 8.488, 4.121, 1.869, 0.3866),
    "CFF": 370.12,
    "P": 1183.3,
    "CFD": 1.6863,
    "PSE": 0.668,
    "JT": 0.3369,
}


@pytest.fixture(scope="module")
def check_a():
    inputs = {k: v for k, v in SURVEY3["inputs"].items() if k != "CFF"}
    return Mill2013().steady_state(inputs, svol=5.99)


def test_survey3_steady_state_matches_check_a_to_half_a_percent(check_a):
    # the notes' check (a) is printed to 3–5 digits: half a per cent holds its rounding
    # and the paper's; the held sump volume is the root's own target (xtol 1e-12,
    # src/mpmkit/plants/_mill2013.py): 1e-9
    assert np.allclose(check_a.states, CHECK_A["states"], rtol=5e-3)
    assert check_a.inputs["CFF"] == pytest.approx(CHECK_A["CFF"], rel=5e-3)
    for key in ("P", "CFD", "PSE", "JT"):
        assert check_a.outputs[key] == pytest.approx(CHECK_A[key], rel=5e-3), key
    assert check_a.outputs["SVOL"] == pytest.approx(5.99, rel=1e-9)


def test_the_sump_integrates_any_cff_imbalance(check_a):
    # SVOL' = mill discharge + SFW − CFF: a CFF 10 m³/h above the balance drains the sump
    # at exactly 10 m³/h (the reason the circuit needs a level loop)
    mill = Mill2013()
    x = check_a.states
    u = np.array([check_a.inputs[k] for k in ("MIW", "MFS", "MFB", "SFW", "CFF")])
    u[4] += 10.0
    dx = mill.rhs(x, u)
    # a balance by construction: round-off of sums of O(400) m³/h flows, ~1e-13: 1e-9
    assert dx[5] + dx[6] == pytest.approx(-10.0, abs=1e-9)
    assert np.all(np.isfinite(dx)) and np.any(dx[:5] != 0)  # the cyclone returns to the mill


def test_harder_ore_gives_coarser_product_and_worn_liners_too(check_a):
    # at a fixed ore feed the mill breaks less, fills up and sends coarser product on: 2 %
    # harder ore or 1 % less breaking power is far enough (at 5 % harder the mill overloads
    # without a fill loop and has no steady state)
    inputs = {k: v for k, v in check_a.inputs.items() if k != "CFF"}
    base = check_a.outputs
    x0 = check_a.states
    hard = Mill2013().with_params(hardness=29.6 * 1.02).steady_state(inputs, 5.99, start=x0)
    worn = Mill2013().with_params(power_factor=0.99).steady_state(inputs, 5.99, start=x0)
    for ss in (hard, worn):
        assert ss.outputs["PSE"] < base["PSE"] and ss.outputs["JT"] > base["JT"]
    with pytest.raises(SettingsError, match="overload"):
        Mill2013().with_params(hardness=29.6 * 1.15).steady_state(inputs, 5.99, start=x0)


def test_bad_parameters_are_refused():
    with pytest.raises(ModelError, match="hardness"):
        Mill2013().with_params(hardness=float("nan"))


def test_rk4_at_the_control_interval_follows_a_stiff_library_integrator(check_a):
    # truth: scipy's Radau (implicit, tight tolerances) over 30 min after a 10 % ore step
    from scipy.integrate import solve_ivp

    mill = Mill2013()
    u = np.array([check_a.inputs[k] for k in ("MIW", "MFS", "MFB", "SFW", "CFF")])
    u[1] *= 1.1
    h, n = 10 / 3600, 180
    x = check_a.states.copy()
    for _ in range(n):
        x = mill.rk4(x, u, h)
    ref = solve_ivp(
        lambda t, z: mill.rhs(z, u), (0, n * h), check_a.states, method="Radau", rtol=1e-10,
        atol=1e-12,
    )  # fmt: skip
    # RK4's global error at h = 10 s is O(h⁴): measured 2e-12 relative (Radau at rtol
    # 1e-10): 1e-6 holds any kernel and still fails a first-order (Euler) step, ~1e-3
    assert np.allclose(x, ref.y[:, -1], rtol=1e-6)
    assert not np.allclose(x, check_a.states, rtol=1e-3)  # the step did move the mill


def test_mill_plant_holds_its_steady_state_and_delays_pse_and_jt_by_a_minute(check_a):
    from mpmkit.plants import MillPlant

    plant = MillPlant()
    u0 = plant.inputs.copy()
    y = plant.run(np.tile(u0, (30, 1)))
    # at rest: RK4 steps from a root at xtol 1e-12 move it by round-off only; 1e-9
    assert np.allclose(y, y[0], rtol=1e-9)
    assert y[0] == pytest.approx([check_a.outputs[k] for k in ("PSE", "JT", "SVOL")], rel=1e-9)
    truth = []
    u = u0 * np.array([1.0, 1.1, 1.0])  # 10 % more ore
    measured = []
    for _ in range(20):
        measured.append(plant.step(u))
        truth.append(plant.true_outputs(u))
    measured, truth = np.array(measured), np.array(truth)
    # the same states read now or 6 samples later: equal to round-off (default rtol 1e-5)
    assert np.allclose(measured[6:, :2], truth[:-6, :2])  # PSE, JT: 6 samples of 10 s late
    assert np.allclose(measured[:, 2], truth[:, 2])  # SLEV at once
    assert truth[-1, 1] > truth[0, 1]  # more ore fills the mill
