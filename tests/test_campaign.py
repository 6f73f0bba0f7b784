"""Campaigns: the same rows locally and on a real Dask cluster, resume, errors recorded."""

import numpy as np
import pandas as pd
import pytest

from mpmkit.campaign import (
    CampaignSettings,
    campaign_report,
    draw_case,
    read_campaign,
    run_campaign,
    run_case,
    truth_of,
)
from mpmkit.campaign._campaign import _write_part
from mpmkit.campaign._run import METHODS
from mpmkit.detection import Summary
from mpmkit.errors import SettingsError
from mpmkit.simulation import ChannelMismatch, Scenario

VOLATILE = ["wall_s", "traceback"]


def comparable(df):
    return (
        df.drop(columns=[c for c in VOLATILE if c in df])
        .sort_values(["key", "method"])
        .reset_index(drop=True)
    )


def test_drawn_cases_are_reproducible_and_within_the_uncertainty():
    a = [draw_case(k, CampaignSettings(1, 5, (12.0,), None)) for k in range(30)]
    b = [draw_case(k, CampaignSettings(1, 5, (12.0,), None)) for k in range(30)]
    assert a == b
    assert 0 < sum(c.null for c in a) < 15
    for c in a:
        for ch in c.scenario.channels:
            # drawn bounds; 1e-12 is the round-off of the draw's arithmetic
            assert 0.2 - 1e-12 <= ch.gain <= 2.0 and ch.delay >= 0.2 - 1e-12


def test_truth_follows_the_analytic_ratios(mill):
    spec = draw_case(0, CampaignSettings(1, 0, (12.0,), None))
    spec = type(spec)(
        0,
        1,
        12.0,
        (),
        Scenario(
            "t",
            (
                ChannelMismatch("PSE", "CFF", gain=1.3, pole=1.0 / 0.8, delay=1.2),
                ChannelMismatch("JT", "SFW", gain=0.9, pole=2.0),
            ),
        ),
    )
    t = truth_of(spec, mill)
    # PSE/CFF: K ratio = 1.3 × 0.8 = 1.04 (higher), τ ratio 0.8 (faster), θ longer
    assert t[("PSE", "CFF")] == {
        "mismatch": "yes",
        "gain": "higher",
        "dynamics": "faster",
        "delay": "longer",
    }
    # integrating channel: the pole change is invisible, the integrator gain is lower
    assert t[("JT", "SFW")] == {
        "mismatch": "yes",
        "gain": "lower",
        "dynamics": None,
        "delay": "none",
    }
    assert t[("SLEV", "MFO")]["mismatch"] == "no"


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "c.parquet"
    return run_campaign(CampaignSettings(3, 11, (12.0,)), out, workers=2, progress=False)


def test_dask_local_cluster_gives_the_same_rows_as_the_local_pool(local_run, tmp_path):
    from distributed import Client, LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        with Client(cluster) as client:
            dask_rows = run_campaign(
                CampaignSettings(3, 11, (12.0,)),
                tmp_path / "d.parquet",
                scheduler=client,
                progress=False,
            )
    assert len(dask_rows) == 3 * len(METHODS)  # a row per case and method
    # other processes (dask workers at one BLAS thread, the pool's at the default): the
    # words exactly, the numbers to 1e-3 relative, what the fits' stopping rule promises
    # (least_squares ftol 0.004/n: parameters within ~0.06 SE, `_refine` in
    # src/mpmkit/detection/timedomain/); another case or seed differs by far more
    pd.testing.assert_frame_equal(
        comparable(dask_rows), comparable(local_run), check_exact=False, rtol=1e-3, atol=1e-9
    )


def test_resume_skips_finished_cases_and_keeps_their_rows(tmp_path):
    out = tmp_path / "r.parquet"
    first = run_campaign(CampaignSettings(2, 3, (12.0,)), out, workers=1, progress=False)
    second = run_campaign(CampaignSettings(3, 3, (12.0,)), out, workers=1, progress=False)
    assert second["key"].nunique() == 3
    kept = second[second["key"].isin(first["key"])].sort_values(["key", "method"])
    np.testing.assert_array_equal(
        kept["wall_s"].to_numpy(), first.sort_values(["key", "method"])["wall_s"].to_numpy()
    )


def test_an_interrupted_run_loses_nothing_written(tmp_path):
    out = tmp_path / "i.parquet"
    spec = draw_case(0, CampaignSettings(1, 9, (12.0,), None))
    rows = run_case(spec)
    _write_part(out, rows)  # as if the run had been killed after its first case
    assert len(read_campaign(out)) == len(METHODS) and not out.exists()
    df = run_campaign(CampaignSettings(2, 9, (12.0,)), out, workers=1, progress=False)
    again = df[df["case"] == 0].sort_values("method")
    np.testing.assert_array_equal(
        again["wall_s"].to_numpy(), pd.DataFrame(rows).sort_values("method")["wall_s"].to_numpy()
    )
    assert out.exists() and not (tmp_path / "i.parquet.parts").exists()


def test_a_failing_case_is_recorded_and_the_campaign_goes_on(tmp_path):
    # case 0 runs 0.3 h: too little data for either method; case 1 is fine
    df = run_campaign(
        CampaignSettings(2, 4, (0.3, 12.0)), tmp_path / "e.parquet", workers=2, progress=False
    )
    bad = df[df["case"] == 0]
    good = df[df["case"] == 1]
    assert bad["error"].str.contains("too little data").all()
    assert good["error"].isna().all()
    rep = campaign_report(df)
    assert rep.n_errors == 1 and rep.n_cases == 2


def _synthetic():
    """Two cases, one channel each: PMR right on both, PCC a miss and a false alarm."""
    rows = []
    for key, truth in (("a", "yes"), ("b", "no")):
        for method, said in (("pmr", truth), ("pcc", "no" if truth == "yes" else "yes")):
            rows.append(
                {
                    "key": key,
                    "case": 0 if key == "a" else 1,
                    "hours": 12.0,
                    "noise": "none",
                    "method": method,
                    "error": None,
                    "X/U.truth_mismatch": truth,
                    "X/U.truth_gain": "higher" if truth == "yes" else "none",
                    "X/U.truth_dynamics": "none",
                    "X/U.truth_delay": "none",
                    "X/U.mismatch": said,
                    "X/U.gain": "higher" if said == "yes" else "none",
                    "X/U.dynamics": "none",
                    "X/U.delay": "none",
                    "X/U.score": 5.0 if said == "yes" else 0.1,
                }
            )
    return pd.DataFrame(rows)


def test_report_rates_on_a_campaign_with_known_answers():
    rep = campaign_report(_synthetic())
    rows = {r[0]: r for r in rep.overview.rows}
    # rates of synthetic rows with known answers: exactly 0 or 1, printed
    assert rows["PMR"][1:5] == ("1.000", "0.000", "0.000", "1.000")
    assert rows["PCC"][1:5] == ("0.000", "1.000", "0.000", "0.000")
    # synthetic rows with known answers: an area of 1 or 0 from a few exact sums (1e-6 default)
    assert rep.roc["pmr"][2] == pytest.approx(1.0)
    assert rep.roc["pcc"][2] == pytest.approx(0.0)
    assert "<img" in rep.as_html()
    # summary() is the table type of every result: the overview, what the plant was first
    summary = rep.summary()
    assert isinstance(summary, Summary) and summary.rows == rep.overview.rows
    assert summary.notes[0] == rep.plant_text()
    assert str(summary) == summary.as_text() and "<table" in summary.as_html()


def test_physical_cases_are_reproducible_and_physically_sensible():
    a = [
        draw_case(k, CampaignSettings(1, 5, (12.0,), None, plant="nonlinear-mill"))
        for k in range(40)
    ]
    assert a == [
        draw_case(k, CampaignSettings(1, 5, (12.0,), None, plant="nonlinear-mill"))
        for k in range(40)
    ]
    assert 0 < sum(c.null for c in a) < 20
    for c in a:
        assert c.plant == "nonlinear-mill" and not c.scenario.channels
        assert 1 <= len(c.physical.changes) <= 2 or c.null
        for ch in c.physical.changes:
            # drawn in [0.05, 0.15]: 1e-12 is the round-off of 1 ± draw
            assert 0.05 - 1e-12 <= abs(ch.factor - 1) <= 0.15 + 1e-12
            if ch.parameter == "power_factor":
                assert ch.factor < 1  # liners wear; they do not grow
    # the same case number of a linear campaign is another case (another key)
    from mpmkit.campaign._run import case_key

    assert case_key(a[0]) != case_key(draw_case(0, CampaignSettings(1, 5, (12.0,), None)))


def test_a_nonlinear_plant_campaign_runs_locally_and_on_dask_alike(tmp_path):
    from distributed import Client, LocalCluster

    noise = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
    settings = CampaignSettings(2, 2, (3.0,), noise, plant="nonlinear-mill")
    local = run_campaign(settings, tmp_path / "l.parquet", workers=2, progress=False)
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        with Client(cluster) as client:
            dask_rows = run_campaign(
                settings, tmp_path / "d.parquet", scheduler=client, progress=False
            )
    assert local["error"].isna().all(), local["error"].dropna().tolist()
    # other processes: words exactly, numbers to the fits' stopping rule (as above)
    pd.testing.assert_frame_equal(
        comparable(dask_rows), comparable(local), check_exact=False, rtol=1e-3, atol=1e-9
    )
    assert set(local["plant"]) == {"nonlinear-mill"}
    # the truth is physics re-linearised, not a drawn channel mismatch: a null case moves
    # no channel (a small change may move none beyond the tolerance either)
    for _, row in local.loc[local["method"] == "pmr"].iterrows():
        words = {row[c] for c in local if c.endswith(".truth_mismatch")}
        assert words == {"no"} or not row["null_case"]
        assert ("parameter" in row["scenario"]) != bool(row["null_case"])
    rep = campaign_report(local)
    assert "re-linearised" in rep.as_text()
    # the same file asked for without the plant is another campaign: refused
    with pytest.raises(SettingsError, match="holds another campaign"):
        run_campaign(CampaignSettings(2, 2, (3.0,), noise), tmp_path / "l.parquet", progress=False)


def test_a_prbs_campaign_runs_its_pmr_cases_under_prbs_and_is_another_campaign(tmp_path):
    from mpmkit.detection import estimate_pmr
    from mpmkit.models import mill
    from mpmkit.simulation import simulate

    out = tmp_path / "p.parquet"
    settings = CampaignSettings(1, 4, (2.0,), excitation="prbs")
    rows = run_campaign(settings, out, workers=1, progress=False)
    pmr = rows.loc[rows["method"] == "pmr"].iloc[0]
    assert pmr["excitation"] == "prbs" and pmr["error"] is None
    # truth: the same case simulated under PRBS by hand gives the same estimate
    spec = draw_case(0, CampaignSettings(1, 4, (2.0,), None, excitation="prbs"))
    rec = simulate(mill(), spec.scenario, "prbs", hours=2.0, seed=spec.seed)
    want = {
        f"{c['output']}/{c['input']}": c["gain"]["ratio"] for c in estimate_pmr(rec).channels()
    }
    # workers=1 runs the case in this process: the same deterministic code on the same seed
    # (the parquet round trip is exact), so equal to round-off
    assert pmr["JT/MFO.gain_ratio"] == pytest.approx(want["JT/MFO"], rel=1e-12)
    assert "PMR excitation: prbs" in campaign_report(rows).as_text()
    with pytest.raises(SettingsError, match="holds another campaign"):
        run_campaign(CampaignSettings(1, 4, (2.0,)), out, workers=1, progress=False)
    with pytest.raises(SettingsError, match="excitation='white'"):
        run_campaign(CampaignSettings(1, 4, (2.0,), excitation="white"), tmp_path / "q.parquet")


def _tank_model(tmp_path, text=None, name="tank.toml"):
    from _plants import PLANT
    from mpmkit.models import load_model

    # LT/FC an integrator (k e^{-θs}/s) with no delay: the draw's two special cases
    text = text or PLANT.replace(
        'input = "FC"\ngain = 0.35\ntime_constant = 8.0\ndelay = 1.0',
        'input = "FC"\nk = 0.05\nintegrator = true\ntheta = 0.0',
    )
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path, load_model(path).tuned_model()


def test_cases_drawn_over_a_model_file_change_its_own_channels_beyond_the_tolerances(tmp_path):
    from mpmkit.detection import Tolerances

    _, model = _tank_model(tmp_path)
    a = [draw_case(k, CampaignSettings(1, 3, (6.0,), None, model=model)) for k in range(200)]
    assert a == [
        draw_case(k, CampaignSettings(1, 3, (6.0,), None, model=model)) for k in range(200)
    ]
    assert 20 < sum(c.null for c in a) < 60  # null share 0.2 of 200
    tol = Tolerances()
    names = {(o.name, i.name) for o in model.outputs for i in model.inputs}
    seen = set()
    for c in a:
        for ch in c.scenario.channels:
            assert (ch.output, ch.input) in names
            key = (ch.output, ch.input)
            # every drawn size lies outside the default tolerance band (±5 %, ±0.3 sample)
            for mult, kind in ((ch.gain, "gain"), (ch.time_constant, "tau")):
                if mult != 1.0:
                    # drawn in [0.1, 0.3]: 1e-12 is the round-off of 1 ± draw
                    assert 0.1 - 1e-12 <= abs(mult - 1.0) <= 0.3 + 1e-12
                    assert abs(mult - 1.0) > max(tol.gain, tol.time_constant)
                    seen.add((key, kind))
            if ch.delay_shift != 0.0:
                shift = ch.delay_shift / model.sample_time
                assert shift == round(shift) and 1 <= abs(shift) <= 3
                seen.add((key, "delay"))
            assert ch.pole == 1.0 and ch.delay == 1.0
            if key == ("LT", "FC"):  # integrating, θ = 0: no τ, the delay only lengthens
                assert ch.time_constant == 1.0 and ch.delay_shift >= 0.0
    assert (("LT", "FC"), "tau") not in seen and len(seen) == 3 * 3 + 2
    # truth: the drawn factors themselves, read as Table 2 words independently of the code
    spec = next(c for c in a if len(c.scenario.channels) >= 2)
    truth = truth_of(spec, model)
    for ch in spec.scenario.channels:
        t = truth[(ch.output, ch.input)]
        assert t["mismatch"] == "yes"
        assert t["gain"] == ("higher" if ch.gain > 1 else "lower" if ch.gain < 1 else "none")
        if ch.delay_shift:
            assert t["delay"] == ("longer" if ch.delay_shift > 0 else "shorter")


def test_a_campaign_over_a_model_file_runs_it_under_its_tuning_and_refuses_another(tmp_path):
    from mpmkit.cli import main
    from mpmkit.detection import estimate_pmr
    from mpmkit.simulation import simulate

    path, model = _tank_model(tmp_path)
    out = tmp_path / "t.parquet"
    run = ["campaign", "--model", str(path), "--cases", "2", "--hours", "8", "--seed", "2",
           "--noise", "TT=0.05,LT=0.1", "--workers", "1", "--quiet",
           "--out", str(out)]  # fmt: skip
    assert main(run) == 0
    rows = read_campaign(out)
    assert set(rows["model"]) == {"tank"} and rows["error"].isna().all()
    # the PMR row is the case simulated and diagnosed by hand, and its truth the drawn one
    spec = draw_case(1, CampaignSettings(1, 2, (8.0,), {"TT": 0.05, "LT": 0.1}, model=model))
    rec = simulate(model, spec.scenario, "dither", hours=8.0, seed=spec.seed,
                   noise={"TT": 0.05, "LT": 0.1})  # fmt: skip
    want = {f"{c['output']}/{c['input']}": c for c in estimate_pmr(rec).channels()}
    pmr = rows.loc[(rows["method"] == "pmr") & (rows["case"] == 1)].iloc[0]
    # --workers 1: the case ran in this process, same code and seed: equal to round-off
    assert pmr["TT/FH.gain_ratio"] == pytest.approx(want["TT/FH"]["gain"]["ratio"], rel=1e-12)
    for (o, i), t in spec.scenario.visible_truth(model).items():
        assert pmr[f"{o}/{i}.truth_mismatch"] == t["mismatch"]
    assert "the tank model with a drawn mismatch" in campaign_report(rows).as_text()
    # another model (LT/FH's gain edited) is another campaign: refused, nothing overwritten
    assert main(run) == 0  # the same file again: resumed, nothing to run
    edited = path.read_text().replace("gain = 0.3\n", "gain = 0.31\n")
    _, other = _tank_model(tmp_path, edited, "edited.toml")
    with pytest.raises(SettingsError, match=r"holds another campaign.*model tank"):
        run_campaign(
            CampaignSettings(2, 2, (8.0,), {"TT": 0.05, "LT": 0.1}, model=other),
            out,
            progress=False,
        )
    assert read_campaign(out).equals(rows)
    with pytest.raises(SettingsError, match=r"spread=0\.9"):
        run_campaign(CampaignSettings(1, 2, model=model, spread=0.9), tmp_path / "s.parquet")
    with pytest.raises(SettingsError, match="give one or the other"):
        settings = CampaignSettings(1, 2, model=model, plant="nonlinear-mill")
        run_campaign(settings, tmp_path / "s.parquet")
    assert main(["campaign", "--spread", "0.1", "--cases", "1", "--out", str(out)]) == 2


def test_each_case_is_judged_under_the_strict_and_the_control_relevant_bands():
    """The same PMR run judged twice: ``pmr`` against ±5 % (any drawn change is a
    direction), ``pmr-control`` against each channel's control band, its truth the drawn
    gain ratio against the band's edges (read off the tolerance table here)."""
    from mpmkit.control import MPCTuning
    from mpmkit.models import wood_berry
    from mpmkit.relevance import control_tolerances

    model = wood_berry()
    from mpmkit.campaign import plan

    spec = plan(CampaignSettings(2, seed=1, hours=(6.0,), model=model, null_share=0.0))[1]
    strict, control, _ = run_case(spec)
    assert (strict["method"], control["method"]) == ("pmr", "pmr-control")
    assert control["error"] is None and control["key"] == strict["key"]
    table = control_tolerances(model, MPCTuning(**wood_berry_mpc()))
    plant = spec.scenario.plant(model)
    for i, j, e in model.G:
        name = f"{model.outputs[i].name}/{model.inputs[j].name}"
        ratio = plant.G[i, j].static_gain / e.static_gain
        lo, hi = table.channel(*name.split("/")).band("gain")
        want = "higher" if ratio > hi else "lower" if ratio < lo else "none"
        assert control[f"{name}.truth_gain"] == want, (name, ratio, lo, hi)
        if abs(ratio - 1) > 0.05:  # beyond ±5 %: a direction under the strict tolerances
            assert strict[f"{name}.truth_gain"] in ("higher", "lower")
    rep = campaign_report(pd.DataFrame([strict, control]))
    assert [r[0] for r in rep.overview.rows] == ["PMR", "PMR-CONTROL"]
    assert {r[0] for r in rep.directions.rows} == {"PMR", "PMR-CONTROL"}


def wood_berry_mpc() -> dict:
    from mpmkit.models import load_model

    return load_model("wood-berry").mpc
