"""The monitor's screen on delay changes: the shifted columns against the shifted element's
own response, a delay change far beyond the linearisation found and confirmed, and the
timeline's data (per parameter, confirmed readings apart, what cannot be estimated).

Truths that do not come from the code under test: the simulated change (channel, delay,
start time), and the response of the model element with its delay set by hand.
"""

import math

import numpy as np
import pytest

from mpmkit.models import mill
from mpmkit.monitoring import Monitor, MonitorSettings, timeline_data
from mpmkit.monitoring._shifts import SHIFTS, ShiftBank
from mpmkit.monitoring._streams import _Stream
from mpmkit.simulation import ChannelMismatch, Scenario, simulate

NOISE = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
TS_H = 10 / 3600  # the mill's sample time in hours


def test_a_shifted_column_is_the_element_with_its_delay_moved():
    model = mill()
    e = model.G[0, 0]  # PSE/CFF: a delay of several samples, so shifts both ways
    bank = ShiftBank([(0, [e], ["phi"])], model.sample_time)
    assert bank.advance[0] >= 1
    u = np.random.default_rng(3).standard_normal((500, 3))
    w = np.vstack([bank.push(u[:200]), bank.push(u[200:])])  # fed in two chunks
    for _, s, sl in bank.layout:
        moved = e.mismatched(dtheta=s * model.sample_time)
        truth = _Stream(moved, model.sample_time).push(u[:, 0])
        # the same recursion on the same samples: equal to round-off of a 500-step filter
        np.testing.assert_allclose(w[:, sl.start], truth, rtol=0, atol=1e-12 * np.abs(truth).max())
    assert {s for _, s, _ in bank.layout} >= set(SHIFTS)


@pytest.fixture(scope="module")
def delayed():
    """PSE/CFF's delay 8 samples longer from 48 h on: set-point PRBS, realistic noise."""
    change = ChannelMismatch("PSE", "CFF", delay_shift=8 * TS_H, start=48.0)
    rec = simulate(mill(), Scenario("d", (change,)), "prbs", duration=84.0, seed=101, noise=NOISE)
    mon = Monitor(mill(), MonitorSettings(window="24h", every="1h"))
    mon.run(rec)
    return mon


def test_a_delay_far_beyond_the_linearisation_is_found_and_confirmed(delayed):
    alarms = [a for a in delayed.alarms if a.kind == "model"]
    assert alarms, "no model alarm"
    a = alarms[0]
    assert (a.output, a.input, a.parameter, a.direction) == ("PSE", "CFF", "delay", "longer")
    # the old screen (linearised at the model) never raised it in 7 days; the full
    # diagnosis of 12 h after this change decides it (3 of 10 seeds on 12 h, so a margin)
    assert 48.0 < a.raised_at <= 48.0 + 24.0
    assert abs(a.start - 48.0) <= 2.0
    # the estimate in samples, against the 8 made: the interval holds it
    lo, hi = a.ci
    assert lo <= 8 * TS_H <= hi
    # no other channel alarmed (the shift is not leaked onto PSE/SFW)
    assert len({(x.output, x.input) for x in alarms}) == 1


def test_the_timeline_data_separate_screen_confirmed_and_unestimable(delayed):
    d = timeline_data(delayed)
    delay = d[("PSE", "CFF", "delay")]
    confirmed = delay["status"] == 2
    alarm = next(a for a in delayed.alarms if a.kind == "model")
    after = delay["t"] > alarm.raised_at
    # every update after the alarm reads the active alarm's estimate, in samples
    assert confirmed[after].all()
    assert np.all(np.abs(delay["value"][after] - 8) < 1.0)  # 8 samples within ±1 (its CI)
    # refreshed with the data since its start: not frozen at the first confirming fit
    assert np.unique(np.round(delay["value"][after], 6)).size >= 2
    # before the change no reading is confirmed, and the screen is near the model
    before = delay["t"] <= 48.0
    assert not confirmed[before].any()
    assert np.nanmax(np.abs(delay["screen"][before])) < 1.5
    # SLEV/MFO: a near-silent channel (gain σ ~1.3 at 24 h even at the Cramér–Rao bound)
    assert d[("SLEV", "MFO", "gain")]["estimable"] is False
    assert d[("JT", "MFO", "gain")]["estimable"] is True
    # integrating channels have no time-constant panel
    assert ("JT", "MFO", "dynamics") not in d
    assert math.isclose(delay["band"][1], 0.3)
