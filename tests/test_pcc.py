"""Partial correlation analysis (paper §4): analytic partial correlations and the step run."""

import numpy as np
import pytest

import mpmkit
from mpmkit.detection import PCCSettings, partial_correlation, partial_cross_correlation
from mpmkit.simulation import closed_loop_null


def test_independent_white_signals_stay_inside_the_band():
    rng = np.random.default_rng(0)
    inside = []
    for _ in range(20):
        x, y = rng.standard_normal((2, 4000))
        z = rng.standard_normal((4000, 2))
        corr, band = partial_cross_correlation(x, y, z, max_lag=50, fir_lags=5)
        # the band is 1.96/√n up to the FIR prewhitening's lost degrees of freedom (< 10 %)
        assert band == pytest.approx(1.96 / np.sqrt(4000), rel=0.1)
        inside.append(np.mean(np.abs(corr) <= band))
    # ~95 % of lags inside a 95 % band: 1,020 lags, SE 0.7 %, 0.93 is 3 SEs below
    assert np.mean(inside) > 0.93


def test_known_linear_dependence_gives_its_analytic_partial_correlation():
    """y = a x + n with x, n white and unit variance: ρ(0) = a / √(a² + 1), other lags 0."""
    rng = np.random.default_rng(1)
    n = 20000
    x, noise = rng.standard_normal((2, n))
    z = rng.standard_normal((n, 1))
    a = 0.75
    corr, band = partial_cross_correlation(x, a * x + noise, z, max_lag=10, fir_lags=3)
    # a correlation from 20,000 samples: SE ~0.005, 0.02 is 4 SEs; the other lags within
    # 3 × their 95 % band (≈ 6 SEs: none of 10 crosses it by chance)
    assert corr[0] == pytest.approx(a / np.sqrt(a**2 + 1), abs=0.02)
    assert np.all(np.abs(corr[1:]) < 3 * band)


def test_a_confounder_shared_by_both_signals_is_removed():
    rng = np.random.default_rng(2)
    n = 20000
    z = rng.standard_normal(n)
    x = z + 0.5 * rng.standard_normal(n)
    y = np.convolve(z, [0.5, 0.5])[:n] + 0.5 * rng.standard_normal(n)
    plain = np.corrcoef(x, y)[0, 1]
    assert plain > 0.5
    corr, band = partial_cross_correlation(x, y, z[:, None], max_lag=5, fir_lags=3)
    assert np.all(np.abs(corr) < 3 * band)  # 3 × the 95 % band, ~6 SEs


@pytest.fixture(scope="module")
def pcc_paper(paper_step):
    return partial_correlation(paper_step)


def test_paper_step_flags_rows_pse_and_jt_and_clears_slev(pcc_paper):
    # in the JT step CFF and SFW move together, so their columns of rows PSE and JT cannot
    # be separated (inconclusive); MFO moves on its own and both its mismatched channels
    # are found; row SLEV is exact (its residual is flat), so none of its channels is
    v = {(c["output"], c["input"]): c["mismatch"] for c in pcc_paper.channels()}
    for (out, inp), verdict in v.items():
        want = "no" if out == "SLEV" else ("yes" if inp == "MFO" else "inconclusive")
        assert verdict == want, (out, inp, verdict)


def test_no_mismatch_step_flags_nothing(none_step):
    r = partial_correlation(none_step)
    assert all(c["mismatch"] == "no" for c in r.channels())
    assert np.all(r.mean == 0)


def test_both_rules_are_reported_and_disagreements_named():
    rec = mpmkit.simulate(
        scenario="none", excitation="step", seed=1, noise={"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
    )
    r = partial_correlation(rec, null=closed_loop_null)
    for c in r.channels():
        assert c["mismatch_paper_rule"] == (
            "yes" if abs(c["average_partial_correlation"]) > 0.01 else "no"
        )
        # tested against the closed-loop null's correlations (the noise fed back)
        mean = abs(c["average_partial_correlation"] - c["closed_loop_null_mean"])
        mean_beyond = mean > c["significance_band"]
        peak = c["peak_partial_correlation"] - c["peak_closed_loop_null"]
        peak_beyond = abs(peak) > c["peak_significance_band"]
        clear = mean + c["significance_band"] <= 0.01
        want = "yes" if mean_beyond or peak_beyond else ("no" if clear else "inconclusive")
        assert c["mismatch"] == want
        assert c["mismatch"] != "yes"  # the plant is the model: no false alarm
        if c["mismatch"] == "inconclusive" and c["mv_share_left"] >= 1e-3:
            # not collinear MVs: the band is too wide to show |mean| < 0.01; the band
            # shrinks as 1/√N, so (band / (0.01 − |mean|))² records would show it
            assert "moved together" not in c["reason"], c["reason"]
            assert f"±{c['significance_band']:.3g}" in c["reason"]
            if mean < 0.01:
                times = (c["significance_band"] / (0.01 - mean)) ** 2
                assert f"about {times:.2g}× this record" in c["reason"]
    if any(not c["rules_agree"] for c in r.channels()):
        assert "disagree" in r.summary().as_text()


def test_setpoint_driven_mvs_need_several_moving_setpoints(paper_step, paper_dither):
    with pytest.raises(mpmkit.DataError, match="moving set-points"):
        partial_correlation(paper_step, PCCSettings(mv_signal="setpoint"))
    r = partial_correlation(paper_dither, PCCSettings(mv_signal="setpoint"))
    assert r.mv_signal == "setpoint" and r.corr.shape == (3, 3, 51)


def test_table3_layout_and_plot(pcc_paper):
    t = pcc_paper.table3()
    assert list(t.index) == ["e_PSE", "e_JT", "e_SLEV"] and list(t.columns) == [
        "u_CFF",
        "u_MFO",
        "u_SFW",
    ]
    fig = pcc_paper.plot()
    assert len([a for a in fig.axes if a.lines]) == 9
    assert len(pcc_paper.to_pandas()) == 9


def test_noise_fed_back_through_the_mpc_is_not_called_a_mismatch():
    """Wood–Berry, plant = model, a set-point step and sensor noise: the noise feeds back
    into the MVs, and partialling on the other MV turns it into a correlation of XB/R's
    residuals at lag 4 (XB/R's delay 7 less XB/S's 3) of about −0.47, far beyond Bartlett's
    band, on every day. Against the closed-loop null (the model as its own plant under its
    MPC with the record's set-points and noise level) it is no mismatch; against 0, as the
    paper tests, it is a false `yes`."""
    from mpmkit.models import wood_berry

    noise = {"XD": 0.03, "XB": 0.015}
    for seed in (0, 1, 2):
        rec = mpmkit.simulate(wood_berry(), "none", "step", seed=seed, noise=noise, hours=24)
        res = partial_correlation(rec, null=closed_loop_null)
        new = {(c["output"], c["input"]): c for c in res.channels()}
        old = partial_correlation(rec, PCCSettings(null_runs=0))
        # physical margin: a strong correlation (< −0.4) that the null runs reproduce to 0.1
        assert res.corr[1, 0, 4] < -0.4 and abs(res.corr[1, 0, 4] - res.null[1, 0, 4]) < 0.1
        assert all(c["mismatch"] != "yes" for c in new.values()), new
        assert old.verdict[1, 0] == "yes"  # the paper's test against 0


def test_without_set_points_or_tuning_no_null_is_simulated_and_no_yes_is_given():
    """A null simulated at constant set-points, for a loop that was dithered, has other
    correlations than the loop that ran: on a matched mill day it made JT and SLEV `yes`.
    So without the record's set-points (a plain export) or its MPC's tuning no null is
    run, and what is significant against 0 (fed-back noise, or a mismatch: nothing tells
    them apart) is `inconclusive`, with the reason."""
    import dataclasses

    from mpmkit.models import wood_berry

    noise = {"XD": 0.03, "XB": 0.015}
    rec = mpmkit.simulate(wood_berry(), "none", "step", seed=0, noise=noise, hours=24)
    no_tuning = dataclasses.replace(rec, tuning=None, tuning_source=None)
    for bare, missing in ((dataclasses.replace(rec, r=None), "set-points"),
                          (no_tuning, "tuning")):  # fmt: skip
        res = partial_correlation(bare, null=closed_loop_null)
        assert res.null is None and res.unchecked[1, 0]  # XB/R: significant against 0
        chans = {(c["output"], c["input"]): c for c in res.channels()}
        assert chans[("XB", "R")]["mismatch"] == "inconclusive"
        assert "no closed-loop null" in chans[("XB", "R")]["reason"]
        assert all(c["mismatch"] != "yes" for c in chans.values())
        assert any(missing in w and "no closed-loop null" in w for w in res.warnings)


def test_without_a_null_to_run_noisy_closed_loop_data_get_no_yes():
    """Detection simulates nothing itself: the closed-loop null is handed in (``null=``).
    Without it, on noisy closed-loop data, what is significant against 0 is `inconclusive`
    and the note says what to give; with it the null is the one the simulator makes."""
    from mpmkit.models import wood_berry

    noise = {"XD": 0.03, "XB": 0.015}
    rec = mpmkit.simulate(wood_berry(), "none", "step", seed=0, noise=noise, hours=24)
    res = partial_correlation(rec)
    assert res.null is None and res.unchecked[1, 0]  # XB/R: significant against 0
    assert all(c["mismatch"] != "yes" for c in res.channels())
    assert any("null=" in w and "no closed-loop null" in w for w in res.warnings)
    calls = []

    def null(record, sigma, runs, seed):
        calls.append((runs, seed, sorted(sigma)))
        return closed_loop_null(record, sigma, runs, seed)

    given = partial_correlation(rec, null=null)
    assert calls == [(4, 0, ["XB", "XD"])]
    assert given.null is not None and not given.unchecked.any()
