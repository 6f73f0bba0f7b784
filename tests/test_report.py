"""The case study end to end: report files, one source of truth, a real headless browser."""

import json
import subprocess

import numpy as np
import pytest

from _browser import browser_command, dump_dom
from mpmkit.cli import main
from mpmkit.detection import plot_pmr
from mpmkit.report import reproduce


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    return reproduce(tmp_path_factory.mktemp("results"), seed=7)


def test_reproduce_writes_report_figures_tables_and_data(case):
    names = {p.name for p in case.files.values()}
    assert {"report.html", "results.json", "diagnosis.csv", "table3.csv"} <= names
    assert {"step.parquet", "dither.parquet", "fig4_pmr_magnitude.png"} <= names
    html = case.report.read_text()
    assert html.count("data:image/png;base64,") == 7
    assert "what does each mismatch cost" in html and "Control-relevant tolerances" in html
    assert "http://" not in html and "https://" not in html  # self-contained
    # the paper's own Table 3/4 values (constants in src/mpmkit/report/_paper.py), not results
    for text in ("Table 3", "Table 4", "Settings", "0.940", "1.143"):
        assert text in html
    doc = json.loads(case.files["results"].read_text())
    assert doc["settings"]["seed_dither"] == 7 and doc["settings"]["sample_time_s"] == 10
    # the control answer of the noise-free dither run against the true cost of each of
    # the paper's mismatches alone: no wrong relevance word
    assert doc["pmr_control"]["score"]["wrong"] == 0
    assert doc["pmr_control"]["control"]["verdict"] in ("harmless", "matters", "inconclusive")


def test_experiment_3_designed_excitation_beside_the_paper_dither(case):
    ex = case.excitation
    names = {p.name for p in case.files.values()}
    assert {"noisy_dither.parquet", "noisy_design.parquet", "excitation_design.toml"} <= names
    assert "Experiment 3" in case.report.read_text()
    for key in ("paper", "design"):
        assert sum(ex["measured"][key].values()) == 36
        assert ex["measured"][key]["wrong"] == 0  # noisy day, no wrong direction
        assert 0 < ex["predicted"][key]["decidable"] <= 36
    doc = json.loads(case.files["results"].read_text())
    assert doc["excitation_design"]["measured"] == ex["measured"]


def test_results_carry_both_pmr_estimates(case):
    doc = json.loads(case.files["results"].read_text())
    # the default (time-domain) estimate keeps its keys, the spectral one sits beside it
    assert doc["pmr"]["estimator"] == "time" == doc["settings"]["pmr"]["estimator"]
    assert doc["pmr_spectral"]["estimator"] == "setpoint"
    assert doc["settings"]["pmr_spectral"]["nperseg"] > 0
    assert doc["pmr_spectral"]["data"] == doc["pmr"]["data"]
    for key in ("pmr", "pmr_spectral"):
        verdicts = {(c["output"], c["input"]): c["mismatch"] for c in doc[key]["channels"]}
        assert len(verdicts) == 9
        assert all(verdicts[("SLEV", mv)] == "no" for mv in ("CFF", "MFO", "SFW")), key
        assert all(verdicts[("PSE", mv)] == "yes" for mv in ("CFF", "MFO", "SFW")), key
    for step in ("M(0)", "M slope", "dP slope"):
        assert {"paper", "truth", "ours", "ours_spectral"} <= set(doc["table4"][step])
    t = doc["table4"]["M(0)"]
    # a day of noisy dither: the estimate's 95 % intervals are about ±1 % of M(0); 2 %
    # holds it and still fails the paper's smallest mismatch (the 0.89 gain ratio, 11 %)
    np.testing.assert_allclose(t["ours_spectral"], t["truth"], rtol=0.02)
    lo, hi = np.moveaxis(np.array(t["ours_spectral_ci"]), -1, 0)
    assert np.all(lo <= np.array(t["ours_spectral"])) and np.all(
        np.array(t["ours_spectral"]) <= hi
    )
    assert (case.out / "pmr_spectral_channels.csv").exists()


def test_summary_puts_the_spectral_verdicts_beside_the_time_domain_ones(case):
    summary = case.summary()
    head = summary.header
    assert head[:5] == ("channel", "PMR mismatch", "gain", "dynamics", "delay")
    assert head[5:9] == (
        "spectral mismatch",
        "spectral gain",
        "spectral dynamics",
        "spectral delay",
    )
    assert head[9] == "PCC mismatch"
    time_rows = {f"{c['output']}/{c['input']}": c for c in case.pmr.channels()}
    spec_rows = {f"{c['output']}/{c['input']}": c for c in case.pmr_spectral.channels()}
    for row in summary.rows:
        t, s = time_rows[row[0]], spec_rows[row[0]]
        assert row[1:5] == (
            t["mismatch"],
            *(t[k]["verdict"] for k in ("gain", "dynamics", "delay")),
        )
        assert row[5:9] == (
            s["mismatch"],
            *(s[k]["verdict"] for k in ("gain", "dynamics", "delay")),
        )
    assert case.files["diagnosis csv"].read_text().splitlines()[0] == ",".join(head)
    first, second = summary.as_text().splitlines()[1:3]  # a wide header takes two lines
    at = first.index("spectral", first.index("delay"))
    assert second[at:].startswith("mismatch")


def test_report_tables_show_both_estimates(case):
    html = case.report.read_text()
    start = html.index("<caption>Diagnosis per channel")
    table = html[start : html.index("</table>", start)]
    assert table.count("<td>time-domain</td>") == 9 and table.count("<td>spectral</td>") == 9
    assert table.count("<td rowspan=2>PSE/CFF</td>") == 1  # one channel, two estimate rows
    for block in ("ours, time-domain", "ours, spectral"):
        assert html.count(f"<th>{block}<br>CFF</th>") == 3  # each step of Table 4


def test_pmr_figure_overlays_the_time_domain_fit_on_the_spectral_estimate(case):
    fig = plot_pmr(case.pmr_spectral, "magnitude", overlay=case.pmr)
    for ax in fig.axes:
        labels = [line.get_label() for line in ax.lines]
        assert labels[:3] == ["estimate", "fit", "time-domain fit"], labels
        overlay = ax.lines[2].get_xdata()
        estimate = ax.lines[0].get_xdata()
        # on the time-domain fit's own grid, within the frequencies the estimate shows
        assert overlay.min() >= estimate.min() and overlay.max() <= estimate.max()
        assert not np.isin(overlay, estimate).all()
        assert len(ax.collections) == 2  # both bands
    plain = plot_pmr(case.pmr_spectral, "magnitude")
    assert all(len(ax.lines) == 2 and len(ax.collections) == 1 for ax in plain.axes)


def test_table4_truth_is_the_analytic_ratio(case):
    t = case.table4["M(0)"]
    # the truth is the plant's and model's elements at ω = 0: a few divisions of the
    # scenario's constants, round-off only (assert_allclose's default rtol 1e-7 holds it)
    np.testing.assert_allclose(t["truth"][0], [1.31 / 1.18, 1.14, 1.31 / 1.19])
    np.testing.assert_allclose(t["truth"][1], [0.35, 0.89, 0.84])
    # a day of noisy dither: the fitted M(0) within its ~±1 % 95 % interval; 2 % with margin
    np.testing.assert_allclose(t["ours"], t["truth"], rtol=0.02)
    # longer PSE/CFF delay: ΔP falls with ω at high frequency by about Δθ = 0.00297 h
    # (a slope of the ratio over the frequency grid: 10 % reads it, a 0 slope fails)
    assert case.table4["dP slope"]["truth"][0][0] == pytest.approx(-0.00297, rel=0.1)
    assert case.table4["dP slope"]["ours"][0][0] == pytest.approx(-0.00297, rel=0.1)


def test_report_verdicts_equal_those_of_diagnose_on_the_same_files(case, tmp_path):
    doc = json.loads(case.files["results"].read_text())
    strict = ["--tolerance", "strict"]
    for name, method, data, extra in (
        ("pmr_control", "pmr", "dither data", []),
        ("pmr", "pmr", "dither data", strict),
        ("pmr_spectral", "pmr", "dither data", ["--estimator", "spectral", *strict]),
        ("pcc", "pcc", "step data", []),
    ):
        out = tmp_path / f"{name}.json"
        args = ["diagnose", str(case.files[data]), "--method", method, *extra]
        assert main([*args, "--json", str(out)]) == 0
        cli = json.loads(out.read_text())["channels"]
        rep = doc[name]["channels"]
        key = ("mismatch", "gain", "dynamics", "delay") if method == "pmr" else ("mismatch",)
        for a, b in zip(cli, rep, strict=True):
            for k in key:
                va = a[k]["verdict"] if isinstance(a[k], dict) else a[k]
                vb = b[k]["verdict"] if isinstance(b[k], dict) else b[k]
                assert va == vb, (name, a["output"], a["input"], k)
            if name == "pmr_control":  # the same costs, to the digit: the same computation
                assert a["control"]["verdict"] == b["control"]["verdict"]
                assert a["control"]["cost_increase"] == pytest.approx(
                    b["control"]["cost_increase"], rel=1e-6, abs=1e-12
                )


def test_report_renders_in_a_headless_browser(case, tmp_path):
    from PIL import Image

    dom, console = dump_dom(case.report, tmp_path / "profile")
    assert 'data-images-loaded="7/7"' in dom  # every embedded figure decoded
    assert not console, console
    shot = tmp_path / "shot.png"
    common = browser_command(tmp_path / "profile")
    url = case.report.resolve().as_uri()
    run = subprocess.run(
        [*common, "--window-size=1280,2400", f"--screenshot={shot}", url],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("L"), dtype=float)
    assert img.shape == (2400, 1280)
    dark = np.mean(img < 200)  # text, table lines and plotted curves
    assert 0.02 < dark < 0.6, dark
    # the figures are there: many distinct grey levels below the first screen
    assert len(np.unique(img[1200:].astype(int))) > 50


@pytest.fixture(scope="module")
def nonlinear(tmp_path_factory):
    """`mpmkit reproduce --case nonlinear` as a user runs it (defaults: PRBS, 24 h)."""
    out = tmp_path_factory.mktemp("nonlinear")
    assert main(["reproduce", "--case", "nonlinear", "--out", str(out)]) == 0
    return out


def test_nonlinear_case_study_scores_against_physics_and_keeps_the_limits(nonlinear):
    from mpmkit.data import read_record

    doc = json.loads((nonlinear / "nonlinear.json").read_text(encoding="utf-8"))
    runs = {r["scenario"]: r for r in doc["runs"]}
    assert list(runs) == ["none", "harder-ore", "liner-wear"]
    # the nominal circuit re-linearised is the shipped model: every ratio 1, no mismatch
    # (up to the identification's stopping rule: least_squares ftol 0.004/n leaves the
    # parameters within ~0.06 standard errors, ~3e-4 relative on the mill's step tests;
    # see IDENTIFIED_REL in test_nonlinear.py. Was 1e-6; another machine gave 1.5e-6)
    for c in runs["none"]["truth"]["channels"]:
        assert c["mismatch"] == "no"
        assert c["ratios"]["gain"] == pytest.approx(1.0, abs=1e-3)
    # physics: harder ore needs less feed to hold the charge at its set-point
    survey3 = runs["none"]["truth"]["operating_point"]["inputs"]["MFO"]
    assert runs["harder-ore"]["truth"]["operating_point"]["inputs"]["MFO"] < 0.95 * survey3
    for r in runs.values():
        assert r["score"]["wrong"] == 0, r["scenario"]
        flagged = {f.split(" ")[0] for f in r["flagged"]}
        assert flagged <= set(r["beyond_tolerance"]), r["scenario"]
    # the MV limits hold in the written step-test data (read back, not the study's count)
    rec = read_record(nonlinear / "nonlinear_step.parquet")
    lo = np.array([v.low for v in rec.model.inputs])
    hi = np.array([v.high for v in rec.model.inputs])
    # hard QP limits: held to daqp's primal_tol (1e-6, engineering units; was exact)
    assert np.all((rec.u >= lo - 1e-6) & (rec.u <= hi + 1e-6))
    assert doc["closed_loop_step"]["mv_samples_outside_limits"] == 0
    jt = rec.model.output_names.index("JT")
    # physical margin: within 5 % of the step's size at its end (noise σ 0.0005 of 0.013)
    assert abs(rec.y[-1, jt] - 0.35) < 0.05 * abs(0.35 - rec.y[0, jt])
    assert doc["settings"]["model_is_shipped_identification"] is True


def test_nonlinear_report_renders_in_a_headless_browser(nonlinear, tmp_path):
    dom, console = dump_dom(nonlinear / "report.html", tmp_path / "profile")
    assert 'data-images-loaded="3/3"' in dom
    assert not console, console
    assert "harder-ore" in dom and "re-linearised truth" in dom


def test_reproduce_refuses_an_excitation_for_the_papers_case(capsys):
    assert main(["reproduce", "--excitation", "dither", "--out", "never-written"]) == 2
    assert "--excitation is for --case nonlinear" in capsys.readouterr().err


def test_monitor_timeline_page_renders_in_a_headless_browser(tmp_path):
    from mpmkit.models import mill
    from mpmkit.monitoring import Monitor, MonitorSettings, timeline_html
    from mpmkit.simulation import ChannelMismatch, Scenario, simulate

    sc = Scenario("drop", (ChannelMismatch("JT", "MFO", gain=0.7, start="30h"),))
    rec = simulate(mill(), sc, "dither", duration=60.0, seed=1,
                   noise={"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05})  # fmt: skip
    mon = Monitor(mill(), MonitorSettings(window="12h", every="1h"))
    mon.run(rec)
    page = tmp_path / "timeline.html"
    page.write_text(timeline_html(mon, "simulated"), encoding="utf-8")
    dom, console = dump_dom(page, tmp_path / "p")
    assert 'data-images-loaded="1/1"' in dom
    assert not console, console
    assert "ALARM JT/MFO gain lower" in dom
