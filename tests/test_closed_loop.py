"""Closed loop: constraints that must hold, the JT step, reproducibility, scenario `none`."""

import numpy as np
import pytest

import mpmkit
from mpmkit.control import MPCTuning


def settling_time(rec, cv, target, band):
    """First time after which |cv − target| stays within band, in hours (inf if never)."""
    y = rec.y[:, rec.model.output_index(cv)]
    outside = np.flatnonzero(np.abs(y - target) > band)
    if outside.size == 0:
        return rec.time[0]
    if outside[-1] == y.size - 1:
        return np.inf
    return rec.time[outside[-1] + 1]


def assert_within_input_bounds(rec):
    for j, v in enumerate(rec.model.inputs):
        # hard QP bounds, held to daqp's primal_tol (1e-6, engineering units): 1e-6 of
        # the range is 2e-4 to 8e-4 here, above it
        tol = 1e-6 * v.range
        assert rec.u[:, j].min() >= v.low - tol, v.name
        assert rec.u[:, j].max() <= v.high + tol, v.name


@pytest.mark.parametrize("scenario", ["none", "paper"])
def test_jt_step_settles_within_band_without_oscillation(scenario):
    rec = mpmkit.simulate(scenario=scenario, excitation="step", hours=10, seed=0)
    t_settle = settling_time(rec, "JT", 0.50, 0.005)
    assert t_settle - 1.0 < 1.0  # step at 1 h; within 0.005 inside an hour (physical margin)
    # no sustained oscillation: the last 4 h stay within 0.1 % of the set-point
    i = rec.model.output_index("JT")
    late = rec.y[rec.time > 6.0, i]
    assert np.max(np.abs(late - 0.50)) < 1e-3  # noise-free: an oscillation breaks it
    assert_within_input_bounds(rec)
    # the step drives MFO to its limit: the bounds are really exercised
    # (on the bound to daqp's primal_tol 1e-6; 1e-4 is 5e-7 of MFO's range of 200)
    assert rec.u[:, 1].max() == pytest.approx(200.0, abs=1e-4)


def test_input_bounds_never_violated_under_dither_and_disturbance():
    rec = mpmkit.simulate(
        scenario="paper",
        excitation=mpmkit.Excitation(kind="dither", sigma={"PSE": 0.01, "JT": 0.01, "SLEV": 1.0}),
        hours=20,
        seed=3,
        noise={"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05},
        disturbances=[mpmkit.Disturbance("PSE", "step", 5.0, -0.02)],
    )
    assert_within_input_bounds(rec)
    # some MV reaches a bound (to 1e-4, under 1e-6 of the ranges: daqp's primal_tol 1e-6
    # with margin)
    assert any(
        np.isclose(rec.u[:, j], v.low, atol=1e-4).any()
        or np.isclose(rec.u[:, j], v.high, atol=1e-4).any()
        for j, v in enumerate(rec.model.inputs)
    )


def test_soft_output_limit_holds_when_set_point_is_beyond_it():
    exc = mpmkit.Excitation.step(cv="JT", to=0.55, at=0.5)  # limit is 0.50
    rec = mpmkit.simulate(scenario="none", excitation=exc, hours=5)
    i = rec.model.output_index("JT")
    # physical margins: a soft limit is held to the slack the weights allow (0.5 % of
    # JT's range above it), the end on the limit within 1 %
    assert rec.y[:, i].max() < 0.50 + 1e-3
    assert rec.y[-1, i] == pytest.approx(0.50, abs=2e-3)


def test_rate_limits_hold_in_closed_loop():
    rec = mpmkit.simulate(
        scenario="paper",
        excitation="step",
        hours=3,
        tuning=MPCTuning(rate_limits=(10.0, 2.0, 10.0)),
    )
    # hard rate constraints of the QP: daqp's primal_tol (1e-6, engineering units)
    assert np.all(np.abs(np.diff(rec.u, axis=0)) <= np.array([10.0, 2.0, 10.0]) + 1e-6)


def test_scenario_none_plant_output_equals_model_output(mill):
    rec = mpmkit.simulate(mill, "none", "dither", hours=5, seed=2)
    yhat = mill.G.channel_outputs(rec.du, mill.sample_time).sum(axis=1).T
    # two exact discretisations of one linear plant (state space vs the elements' filters):
    # round-off of 1,800-step recursions, ~1e-14 of the outputs' size; 1e-12 of it
    np.testing.assert_allclose(rec.dy, yhat, rtol=0, atol=1e-12 * np.abs(yhat).max())


def test_runs_are_reproducible_from_the_seed():
    a = mpmkit.simulate(hours=2, seed=11)
    b = mpmkit.simulate(hours=2, seed=11)
    c = mpmkit.simulate(hours=2, seed=12)
    # the same deterministic code and seed in one process: bit for bit
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.r, b.r)
    assert not np.array_equal(a.r, c.r)
    assert a.meta["seed"] == 11


def test_dither_has_the_specified_standard_deviation(paper_dither):
    sd = (paper_dither.r - paper_dither.model.y_op).std(axis=0)
    # sample SD of ~4,000 correlated dither samples: a few % (3 % is ~3 of its SEs)
    np.testing.assert_allclose(sd, [0.001, 0.001, 0.1], rtol=0.03)


def test_measurement_noise_enters_the_record():
    clean = mpmkit.simulate(scenario="none", hours=2, seed=4)
    noisy = mpmkit.simulate(scenario="none", hours=2, seed=4, noise={"SLEV": 0.05})
    i = clean.model.output_index("SLEV")
    assert 0.02 < np.std(noisy.y[:, i] - clean.y[:, i]) < 0.2  # σ 0.05 (and its loop echo)


def test_duration_is_in_model_time_units_and_takes_a_unit():
    from mpmkit.errors import SettingsError

    a = mpmkit.simulate(duration=0.5, seed=1)
    b = mpmkit.simulate(duration="30min", seed=1)
    c = mpmkit.simulate(hours=0.5, seed=1)
    assert a.n_samples == b.n_samples == c.n_samples == 180
    # one run asked three ways, same process and seed: bit for bit
    np.testing.assert_array_equal(a.y, b.y)
    np.testing.assert_array_equal(a.y, c.y)
    assert a.meta["duration"] == 0.5 and a.meta["time_unit"] == "h" and a.meta["hours"] == 0.5
    with pytest.raises(SettingsError, match="not both"):
        mpmkit.simulate(duration=1, hours=1)
    with pytest.raises(SettingsError, match="need at least 2") as err:
        mpmkit.simulate(duration="10s")
    assert err.value.parameter == "duration"
    with pytest.raises(SettingsError, match="horizon=0"):
        MPCTuning(horizon=0)


def test_the_loop_in_blocks_equals_one_pass_whatever_its_length_and_progress_cadence():
    from mpmkit.control import MPC, _loop

    m = mpmkit.mill()
    loop = MPC(m, MPCTuning()).closed_loop(m.G.realize(m.sample_time))
    rng = np.random.default_rng(3)
    n = 4567  # not a multiple of the block
    r = rng.standard_normal((n, 3)) * 0.001
    v = rng.standard_normal((n, 3)) * np.array([0.0005, 0.0005, 0.05])
    a = loop.run(r, v, progress=lambda k: None, chunk=7)
    b = loop.run(r, v, chunk=2000)
    # the same arithmetic in the same order: equal to the last bit
    assert np.array_equal(a.du, b.du) and np.array_equal(a.y, b.y)
    old = _loop._BLOCK
    try:
        _loop._BLOCK = n  # the whole run's known parts at once, as before blocks
        c = loop.run(r, v)
    finally:
        _loop._BLOCK = old
    # one matrix product against 3 blocks of it: BLAS may sum a row in another order (seen
    # on another kernel: 3e-12 on moves of 18 m³/h), carried through the loop and its QP;
    # 1e-10 of the largest value holds that with margin and fails any real difference
    for got, want in ((c.du, b.du), (c.y, b.y)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10 * np.abs(want).max())
