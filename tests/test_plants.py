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
