"""What a new user and a hostile input hit (issue 13): one test per numbered item.

Each test names its item. The truth is outside the code under test: the file as written
on disk, a plant element computed by hand, an exit code, a line number counted in the
file, a process table.
"""

import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import mpmkit
import mpmkit.detection
from _plants import PLANT
from mpmkit.cli import main
from mpmkit.data import read_record
from mpmkit.errors import DataError, ModelError, SettingsError
from mpmkit.models import load_model
from mpmkit.simulation import Excitation, load_scenario

COLUMNS = '\n[columns]\n"TI-1.PV" = "TT"\n'
MPMKIT = [sys.executable, "-m", "mpmkit.cli"]


@pytest.fixture
def plant(tmp_path):
    f = tmp_path / "plant.toml"
    f.write_text(PLANT + COLUMNS, encoding="utf-8")
    return f


@pytest.fixture
def run(tmp_path, plant, capsys):
    """A 6 h dithered run of the tank plant as CSV (with metadata)."""
    out = tmp_path / "run.csv"
    args = ["simulate", "--model", str(plant), "--scenario", "none", "--hours", "6"]
    assert main([*args, "--out", str(out)]) == 0
    capsys.readouterr()
    return out


def _scenario(tmp_path, body: str) -> Path:
    f = tmp_path / "scen.toml"
    f.write_text('name = "s"\n[[channel]]\noutput = "TT"\ninput = "FH"\n' + body)
    return f


def _err(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and "internal error" not in err, err
    return err


# -- units and semantics ---------------------------------------------------------------
def test_01_hours_are_hours_on_a_minute_plant(tmp_path, plant, capsys):
    out = tmp_path / "h.parquet"
    assert main(["simulate", "--model", str(plant), "--hours", "2", "--out", str(out)]) == 0
    rec = read_record(out)
    assert rec.n_samples == 120  # 2 h of 1-min samples
    assert rec.meta["duration"] == 120.0 and rec.model.time_unit == "min"
    assert rec.meta["hours"] == 2.0


def test_02_delay_shift_is_in_the_model_time_unit(tmp_path, plant):
    model = load_model(plant).model
    shifted = load_scenario(_scenario(tmp_path, "delay_shift = 2.0\n")).plant(model)
    assert shifted.G[0, 0].theta == 3.0  # 1 min + 2 min: a sum of whole numbers, exact


def test_03_time_constant_changes_tau_and_keeps_the_gain(tmp_path, plant):
    model = load_model(plant).model
    p = load_scenario(_scenario(tmp_path, "time_constant = 1.5\n")).plant(model).G[0, 0]
    # a scaled element: a few flops on the file's values, round-off
    assert p.static_gain == pytest.approx(0.5, rel=1e-12)
    assert p.time_constant == pytest.approx(7.5, rel=1e-12)


def test_04_delays_name_their_unit_in_text_and_json(tmp_path, run, capsys):
    js = tmp_path / "d.json"
    assert main(["diagnose", str(run), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "delay Δθ [samples of 1 min]" in out and "(Δθ in min = samples × 1)" in out
    doc = json.loads(js.read_text())
    delay = doc["channels"][0]["delay"]
    assert delay["unit"] == "min" and "difference_samples" in delay
    assert doc["units"]["pole_limit"] == "1/min" and doc["units"]["record_needed"] == "min"


def test_05_gaps_and_segments_are_warnings_in_the_json(tmp_path, run, capsys):
    lines = run.read_text().splitlines()
    cut = tmp_path / "gap.csv"
    cut.write_text("\n".join(lines[:150] + lines[170:]) + "\n")  # 20 rows missing
    js = tmp_path / "g.json"
    assert main(["diagnose", str(cut), "--json", str(js)]) == 0
    notes = json.loads(js.read_text())["warnings"]
    assert any("jump(s) in time" in n for n in notes)
    assert any("2 segments" in n for n in notes)
    assert "2 segments" in _err(capsys)


def test_06_spectral_fallback_to_direct_is_a_warning(tmp_path, plant, capsys):
    day = tmp_path / "day.csv"
    assert main(["simulate", "--model", str(plant), "--hours", "24", "--out", str(day)]) == 0
    df = pd.read_csv(day, skiprows=1).drop(columns=["TT_SP", "LT_SP"])
    bare = tmp_path / "bare.csv"
    df.to_csv(bare, index=False)
    js = tmp_path / "s.json"
    args = ["diagnose", str(bare), "--model", str(plant), "--estimator", "spectral"]
    assert main([*args, "--json", str(js)]) == 0
    doc = json.loads(js.read_text())
    assert any("direct one (eq. 17)" in n and "withheld" in n for n in doc["warnings"])
    assert all(c["mismatch"] == "inconclusive" for c in doc["channels"])


def test_06_a_direct_fallback_under_feedback_names_no_direction(tmp_path):
    """More MVs than set-points (2 × 3): each row's spectral estimate has fewer
    instruments than channels and falls back to the direct one, which the noise fed back
    through the MPC biases. On a matched plant it said PRES/VENT `lower`, 0.85
    [0.81, 0.89], on 3 of 3 days (truth 1). Its verdicts are withheld and the note says
    why and what would decide them; the time-domain estimate of the same record decides."""
    from _plants import EVAPORATOR

    f = tmp_path / "evap.toml"
    f.write_text(EVAPORATOR, encoding="utf-8")
    model = load_model(str(f)).model
    noise = {"TEMP": 0.05, "PRES": 0.3}
    rec = mpmkit.simulate(model, "none", Excitation(), hours=72, seed=1, noise=noise)
    with_spectral = mpmkit.detection.estimate_pmr(
        rec, mpmkit.detection.PMRSettings(estimator="spectral")
    )
    assert [c["mismatch"] for c in with_spectral.channels()] == ["inconclusive"] * 6
    note = [w for w in with_spectral.warnings if "direct one (eq. 17)" in w]
    assert len(note) == 2 and "2 of its 2 recorded set-point(s) move" in note[0]
    assert "needs at least 3 independently moving set-points" in note[0]
    # the estimate itself is kept (for the figures), and it is off by the bias warned of
    vent = with_spectral.fits[1][2]
    assert math.isfinite(vent.gain.estimate) and abs(vent.gain.estimate - 1) > 0.05
    timed = mpmkit.detection.estimate_pmr(rec, mpmkit.detection.PMRSettings(estimator="time"))
    assert sum(c["mismatch"] == "no" for c in timed.channels()) >= 2
    assert all(c["mismatch"] != "yes" for c in timed.channels())


def test_07_column_map_names_unknown_variables_absent_tags_and_file_lines(
    tmp_path, run, plant, capsys
):
    args = ["diagnose", str(run), "--model", str(plant)]
    assert main([*args, "--column", "FIC-102.PV=SS"]) == 2
    assert "'SS' is not a variable of model tank" in _err(capsys)
    # a mapped tag absent from the file, whose model name is there: said, not silent
    js = tmp_path / "t.json"
    assert main([*args, "--column", "NOPE-9=LT", "--json", str(js)]) == 0
    assert any("'NOPE-9' is not in the file" in n for n in json.loads(js.read_text())["warnings"])
    # a bad value: the tag the file uses, and the line of the file
    df = pd.read_csv(run, skiprows=1).rename(columns={"TT": "TI-1.PV"})
    df = df.astype({"TI-1.PV": object})
    df.loc[300, "TI-1.PV"] = "abc"
    bad = tmp_path / "bad.csv"
    df.to_csv(bad, index=False)
    assert main(["diagnose", str(bad), "--model", str(plant)]) == 2
    err = _err(capsys)
    assert "column 'TI-1.PV' (TT), line 302" in err  # header is line 1, data row 301
    assert bad.read_text().splitlines()[301].count("abc") == 1


def test_08_every_mpc_key_is_documented(capsys):
    assert main(["model", "show", "mill"]) == 0
    shown = capsys.readouterr().out
    readme = (Path(__file__).parents[1] / "README.md").read_text(encoding="utf-8")
    for key in ("horizon", "control_horizon", "q", "r", "rate_limits", "soft_constraints"):
        assert f"{key} = " in shown
        assert f"`{key}`" in readme


def test_09_model_show_keeps_columns_and_the_gain_time_constant_form(tmp_path, plant, capsys):
    assert main(["model", "show", str(plant)]) == 0
    text = capsys.readouterr().out
    assert '"TI-1.PV" = "TT"' in text and "time_constant = 5.0" in text and "k = " not in text
    again = tmp_path / "again.toml"
    again.write_text(text)
    a, b = load_model(plant), load_model(again)
    assert a.model == b.model and a.columns == b.columns


def test_10_default_dither_stays_above_the_noise(tmp_path, plant, capsys):
    model = load_model(plant).model
    assert Excitation().sigmas(model) == {"TT": 0.1, "LT": 0.3}  # 0.5 % of the ranges
    assert Excitation().sigmas(model, {"TT": 0.2, "LT": 0.5}) == {"TT": 0.4, "LT": 1.0}
    out = tmp_path / "n.parquet"
    args = ["simulate", "--model", str(plant), "--hours", "1", "--noise", "TT=0.2,LT=0.5"]
    assert main([*args, "--out", str(out)]) == 0
    assert "dither σ per CV set-point: TT=0.4 degC, LT=1 %" in capsys.readouterr().out
    assert read_record(out).meta["excitation"]["sigma"] == {"TT": 0.4, "LT": 1.0}


def test_11_step_names_its_cv_and_can_choose_another(tmp_path, plant, capsys):
    out = tmp_path / "s.csv"
    base = ["simulate", "--model", str(plant), "--excitation", "step", "--hours", "1"]
    assert main([*base, "--out", str(out)]) == 0
    assert "step: set-point of TT from 40 to 42 degC" in capsys.readouterr().out
    assert main([*base, "--step-cv", "LT", "--step-to", "55", "--out", str(out), "--force"]) == 0
    assert "set-point of LT from 50 to 55 %" in capsys.readouterr().out
    rec = read_record(out)
    assert rec.r[-1, 1] == 55.0 and rec.r[-1, 0] == 40.0  # the given set-points, exact


def test_12_a_closed_pipe_is_not_an_error(run):
    # the reader goes away before the first line is written (`| head` that has read its
    # fill): every write then fails with EPIPE, which must end the command quietly
    for cmd in (["model", "show", "mill"], ["diagnose", str(run)]):
        p = subprocess.Popen(
            MPMKIT + cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        p.stdout.close()
        err = p.stderr.read()
        assert p.wait(timeout=120) == 141, err
        assert err == "", err


def test_13_a_cv_outside_its_limits_is_warned(tmp_path, capsys):
    tight = tmp_path / "tight.toml"
    tight.write_text(PLANT.replace("high = 50.0", "high = 40.3"))
    out = tmp_path / "t.parquet"
    args = ["simulate", "--model", str(tight), "--dither", "TT=0.5,LT=0.3", "--hours", "24"]
    assert main([*args, "--out", str(out)]) == 0
    err = _err(capsys)
    rec = read_record(out)  # noise-free: y is the plant output
    at = int((rec.y[:, 0] >= 40.3 - 1e-5).sum())
    assert at > 0 and rec.meta["cv_at_limits"]["TT"] == at
    assert f"CV TT was at or beyond its limits [30, 40.3] degC at {at} of 1440 samples" in err


def test_14_unestimable_ratios_and_long_notes_keep_the_table_at_100_columns(tmp_path, capsys):
    data = tmp_path / "m.parquet"
    noise = "PSE=0.0005,JT=0.0005,SLEV=0.05"
    assert main(["simulate", "--hours", "6", "--noise", noise, "--out", str(data)]) == 0
    capsys.readouterr()
    assert main(["diagnose", str(data), "--estimator", "spectral"]) == 0
    out = capsys.readouterr().out
    assert max(map(len, out.splitlines())) <= 100
    assert not re.search(r"\d[eE][+-]\d", out)  # no 1e15-style numbers in the table


def test_15_partial_correlation_peak_and_collinear_mvs(tmp_path, plant, paper_step):
    # collinear MVs: in the JT step CFF and SFW move together; partialling leaves ~nothing
    res = mpmkit.detection.partial_correlation(paper_step)
    by = {(c["output"], c["input"]): c for c in res.channels()}
    for inp in ("CFF", "SFW"):
        c = by[("JT", inp)]
        assert c["mismatch"] == "inconclusive" and c["mv_share_left"] < 1e-3
        assert "moved together" in c["reason"]
    assert any("cannot tell" in w for w in res.warnings)
    # a delay mismatch: correlations of both signs cancel in the mean over lags 0…50;
    # the largest lag is far beyond its band, so the channel is found
    model = load_model(plant).model
    scen = load_scenario(_scenario(tmp_path, "delay_shift = 3.0\n"))
    rec = mpmkit.simulate(model, scen, "dither", hours=8, seed=3)
    pcc = mpmkit.detection.partial_correlation(rec)
    ch = {(c["output"], c["input"]): c for c in pcc.channels()}
    tt = ch[("TT", "FH")]
    # (the bands are the estimator's own 95 % ones; the peak clears twice its band)
    assert abs(tt["average_partial_correlation"]) < tt["significance_band"]  # mean: no
    assert abs(tt["peak_partial_correlation"]) > 2 * tt["peak_significance_band"]
    assert tt["mismatch"] == "yes" and tt["mismatch_paper_rule"] == "no"
    # the matched channel of the noisy row: its band (about ±0.09) cannot exclude the
    # paper's 0.01, so 'inconclusive', never a silent 'no'; the exact row LT stays 'no'
    assert ch[("TT", "FC")]["mismatch"] == "inconclusive"
    assert [ch[k]["mismatch"] for k in [("LT", "FH"), ("LT", "FC")]] == ["no"] * 2


# -- silent wrong results --------------------------------------------------------------
def test_16_a_duplicated_header_is_an_error(tmp_path, run):
    lines = run.read_text().splitlines()
    lines[1] = lines[1].replace(",LT,", ",TT,")
    dup = tmp_path / "dup.csv"
    dup.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"dup.csv:2: column 'TT' appears twice"):
        read_record(dup)


@pytest.mark.parametrize("level", ["0", "1.5", "nan", "1"])
def test_17_confidence_out_of_range_is_refused(run, capsys, level):
    assert main(["diagnose", str(run), "--confidence", level]) == 2
    assert "--confidence" in _err(capsys)


def test_18_boolean_and_absurd_values_are_refused(tmp_path, run):
    rec = read_record(run)
    df = rec.to_pandas()
    table = pa.Table.from_pandas(df.assign(FH=df["FH"] > 50), preserve_index=False)
    meta = json.dumps(rec.metadata())
    pq.write_table(table.replace_schema_metadata({"mpmkit": meta}), tmp_path / "b.parquet")
    with pytest.raises(DataError, match=r"column 'FH' holds true/false values"):
        read_record(tmp_path / "b.parquet")
    lines = run.read_text().splitlines()
    head = lines[1].split(",")
    row = lines[30].split(",")
    row[head.index("FC")] = "1e308"
    lines[30] = ",".join(row)
    big = tmp_path / "big.csv"
    big.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"column 'FC', line 31: value 1e\+308 is not a plausible"):
        read_record(big)


def test_19_another_model_than_the_files_is_said(tmp_path, run, capsys):
    other = tmp_path / "other.toml"
    other.write_text(PLANT.replace('name = "tank"', 'name = "other"').replace("-0.4", "20.0"))
    js = tmp_path / "o.json"
    assert main(["diagnose", str(run), "--model", str(other), "--json", str(js)]) == 0
    notes = json.loads(js.read_text())["warnings"]
    assert any("recorded with another model (name 'tank', not 'other')" in n for n in notes)
    assert any("element TT/FC" in n for n in notes)
    # metadata that borrows a built-in's name for another model
    text = run.read_text().replace('"name":"tank"', '"name":"mill"', 1)
    borrowed = tmp_path / "borrowed.csv"
    borrowed.write_text(text)
    with pytest.warns(UserWarning, match="named 'mill' but is not the built-in mill"):
        read_record(borrowed)


def test_20_outputs_never_overwrite_inputs_or_existing_files(tmp_path, run, plant, capsys):
    before = run.read_bytes()
    assert main(["diagnose", str(run), "--json", str(run)]) == 2
    assert "would overwrite the input file" in _err(capsys)
    assert main(["diagnose", str(run), "--write-model", str(run), "--force"]) == 2
    assert "would overwrite the input file" in _err(capsys)
    js = tmp_path / "d.json"
    js.write_text("{}")
    assert main(["diagnose", str(run), "--json", str(js)]) == 2
    assert "exists" in _err(capsys) and js.read_text() == "{}"
    assert main(["diagnose", str(run), "--json", str(js), "--force"]) == 0
    assert json.loads(js.read_text())["model"] == "tank"
    assert run.read_bytes() == before
    capsys.readouterr()
    # --json - writes the document to standard output, and the table goes to stderr
    assert main(["diagnose", str(run), "--json", "-"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["model"] == "tank" and "Plant-model ratio" in out.err


# -- crashes, hangs, tracebacks --------------------------------------------------------
def _model_file(tmp_path, old: str, new: str, extra: str = "") -> Path:
    f = tmp_path / "m.toml"
    f.write_text(PLANT.replace(old, new, 1) + extra)
    return f


def test_21_a_huge_horizon_is_refused_with_its_line(tmp_path, capsys):
    f = _model_file(tmp_path, "", "", "\n[mpc]\nhorizon = 100000\n")
    out = tmp_path / "x.csv"
    assert main(["simulate", "--model", str(f), "--hours", "1", "--out", str(out)]) == 2
    err = _err(capsys)
    lines = f.read_text().splitlines()
    assert f"m.toml:{lines.index('horizon = 100000') + 1}: [mpc]" in err
    assert "horizon=100000 must be a whole number of samples from 1 to 2,000" in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("delay = 1.0", "delay = 1e6", "1,000,000 samples; at most 10,000"),
        ("gain = 0.5", "gain = 1e300", "out of range"),
        ("gain = 0.5", "gain = 1e-300", "out of range"),
    ],
)
def test_22_absurd_model_values_fail_fast(tmp_path, capsys, old, new, message):
    f = _model_file(tmp_path, old, new)
    t0 = time.perf_counter()
    args = ["simulate", "--model", str(f), "--hours", "1", "--out", str(tmp_path / "a.csv")]
    assert main(args) == 2
    assert message in _err(capsys)
    assert time.perf_counter() - t0 < 10


def test_22_a_ten_hour_delay_works_and_extreme_mv_values_are_refused(tmp_path, run, capsys):
    f = _model_file(tmp_path, "delay = 2.0", "delay = 600.0")  # 10 h on LT/FH
    out = tmp_path / "long.parquet"
    assert main(["simulate", "--model", str(f), "--hours", "12", "--out", str(out)]) == 0
    assert read_record(out).model.G[1, 0].theta == 600.0  # the file's value, kept exactly
    df = pd.read_csv(run, skiprows=1)
    df["FH"] = np.where(np.arange(len(df)) % 2, 1e308, -1e308)
    alt = tmp_path / "alt.csv"
    df.to_csv(alt, index=False)
    assert main(["diagnose", str(alt), "--model", str(run.with_name("plant.toml"))]) == 2
    assert "not a plausible FH [%]" in _err(capsys)


@pytest.mark.parametrize(
    "args",
    [
        ["--hours", "nan"],
        ["--hours", "inf"],
        ["--hours", "1e9"],
        ["--seed", "-1"],
    ],
)
def test_23_bad_simulate_settings_exit_2(tmp_path, capsys, args):
    assert main(["simulate", *args, "--out", str(tmp_path / "x.csv")]) == 2
    assert "mpmkit: error: " in _err(capsys)


def test_23_bad_files_and_flags_exit_2(tmp_path, run, plant, capsys):
    scen = _scenario(tmp_path, "delay_shift = 1e6\n")
    out = str(tmp_path / "x.csv")
    assert main(["simulate", "--model", str(plant), "--scenario", str(scen), "--out", out]) == 2
    assert "at most 10,000 samples" in _err(capsys)
    f = _model_file(tmp_path, "", "", '\n[mpc]\nrate_limits = "fast"\n')
    assert main(["simulate", "--model", str(f), "--out", out]) == 2
    assert "rate_limits='fast' must be a list of numbers" in _err(capsys)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(PLANT.replace('unit = "degC"', 'unit = "°C"').encode("latin-1"))
    assert main(["model", "show", str(latin)]) == 2
    assert "not UTF-8 text" in _err(capsys)
    rec = read_record(run)
    table = pa.Table.from_pandas(rec.to_pandas(), preserve_index=False)
    pq.write_table(table.replace_schema_metadata({"mpmkit": "{not json"}), tmp_path / "j.parquet")
    assert main(["diagnose", str(tmp_path / "j.parquet")]) == 2
    assert "metadata is not valid JSON" in _err(capsys)
    assert main(["diagnose", str(run), "--plot", str(tmp_path / "p.txt")]) == 2
    err = _err(capsys)
    assert "--plot" in err and ".png" in err
    assert capsys.readouterr().out == ""  # refused before any result is printed
    camp = ["campaign", "--cases", "1", "--hours", "1", "--out", str(tmp_path / "c.parquet")]
    assert main([*camp, "--scheduler", "foo"]) == 2
    assert "expected a Dask scheduler address" in _err(capsys)


def test_23_ctrl_c_stops_a_campaign_cleanly_and_it_resumes(tmp_path):
    out = tmp_path / "c.parquet"
    cmd = [*MPMKIT, "campaign", "--cases", "6", "--hours", "2", "--workers", "2"]
    p = subprocess.Popen([*cmd, "--out", str(out), "--quiet"], stderr=subprocess.PIPE, text=True)
    parts = Path(str(out) + ".parts")
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("*.parquet"))) < 1:
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "rerun the same command to resume" in err
    saved = len(list(parts.glob("*.parquet")))
    assert 1 <= saved < 6
    done = subprocess.run(
        [*cmd, "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert pd.read_parquet(out)["key"].nunique() == 6


def test_24_misleading_messages_are_now_right(tmp_path, run, plant, capsys):
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + run.read_bytes())
    assert read_record(bom).n_samples == read_record(run).n_samples
    # timestamps with offsets across the spring DST change (+01:00 → +02:00)
    df = pd.read_csv(run, skiprows=1)
    stamps = pd.date_range("2024-03-31 00:00", periods=len(df), freq="1min", tz="Europe/Berlin")
    df["time"] = [s.isoformat() for s in stamps]
    tz = tmp_path / "tz.csv"
    df.to_csv(tz, index=False)
    rec = read_record(tz, model=load_model(plant).model)
    # time stamps to model minutes: a subtraction and a division, round-off (default rtol)
    assert rec.n_samples == len(df) and np.allclose(np.diff(rec.time), 1.0)
    empty = tmp_path / "empty.csv"
    pd.read_csv(run, skiprows=1).assign(FC=np.nan).to_csv(empty, index=False)
    with pytest.raises(DataError, match=r"column 'FC' has no values"):
        read_record(empty, model=load_model(plant).model)
    with pytest.raises(ModelError, match=r"integrator = 'yes' must be true or false"):
        bad = PLANT.replace("gain = 0.5\ntime_constant = 5.0", 'k = 0.1\nintegrator = "yes"')
        (tmp_path / "i.toml").write_text(bad)
        load_model(tmp_path / "i.toml")
    with pytest.raises(ModelError, match=r"k=1e-300 is out of range"):
        mpmkit.Element(1e-300, 0.1, 0.0)
    assert "Broken pipe" not in capsys.readouterr().err


def test_24_an_unreachable_scheduler_is_named(tmp_path, capsys):
    out = tmp_path / "c.parquet"
    args = ["campaign", "--cases", "1", "--hours", "1", "--out", str(out)]
    assert main([*args, "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in _err(capsys)


# -- data loss and mixing --------------------------------------------------------------
def _die_once(spec):
    """A campaign task whose first try of case 1 kills its worker process."""
    from mpmkit.campaign import run_case

    marker = Path(os.environ["MPMKIT_TEST_MARKER"])
    if spec.case == 1 and not marker.exists():
        marker.write_text("died")
        os._exit(9)
    return run_case(spec)


def test_25_a_killed_worker_is_retried_not_recorded(tmp_path, monkeypatch):
    import mpmkit.campaign._campaign as camp

    monkeypatch.setenv("MPMKIT_TEST_MARKER", str(tmp_path / "marker"))
    monkeypatch.setattr(camp, "run_case", _die_once)
    df = camp.run_campaign(
        camp.CampaignSettings(3, 0, (1,)), tmp_path / "c.parquet", workers=2, progress=False
    )
    assert (tmp_path / "marker").exists()  # the worker did die once
    assert df["key"].nunique() == 3 and df["error"].isna().all()


def test_25_case_errors_are_kept_and_retried_on_request(tmp_path, monkeypatch):
    import mpmkit.campaign._campaign as camp

    out = tmp_path / "c.parquet"
    real = camp.run_case

    def broken(spec):
        rows = real(spec)
        if spec.case == 0:
            rows = [{**r, "error": "RuntimeError: boom"} for r in rows]
        return rows

    monkeypatch.setattr(camp, "run_case", broken)
    df = camp.run_campaign(camp.CampaignSettings(2, 0, (1,)), out, workers=1, progress=False)
    assert df.loc[df["case"] == 0, "error"].notna().all()
    monkeypatch.setattr(camp, "run_case", real)
    again = camp.run_campaign(camp.CampaignSettings(2, 0, (1,)), out, workers=1, progress=False)
    assert again.loc[again["case"] == 0, "error"].notna().all()  # not retried by default
    fixed = camp.run_campaign(
        camp.CampaignSettings(2, 0, (1,)), out, workers=1, progress=False, retry_failed=True
    )
    assert fixed["error"].isna().all()


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")
def test_25_workers_die_with_their_parent(tmp_path):
    cmd = [*MPMKIT, "campaign", "--cases", "4", "--hours", "24", "--workers", "2", "--quiet"]
    p = subprocess.Popen([*cmd, "--out", str(tmp_path / "c.parquet")])
    deadline = time.time() + 60
    kids: list[int] = []
    while time.time() < deadline and len(kids) < 2:
        time.sleep(0.2)
        kids = _children(p.pid)
    assert len(kids) >= 2
    p.kill()
    p.wait()
    deadline = time.time() + 20
    while time.time() < deadline and any(_state(k) not in ("gone", "Z") for k in kids):
        time.sleep(0.2)
    alive = [k for k in kids if Path(f"/proc/{k}/stat").exists() and _state(k) != "Z"]
    assert not alive


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


def test_26_a_campaign_file_refuses_other_arguments(tmp_path, run, capsys):
    out = tmp_path / "c.parquet"
    base = ["campaign", "--cases", "2", "--hours", "1", "--workers", "1", "--quiet"]
    assert main([*base, "--out", str(out)]) == 0
    before = pd.read_parquet(out)
    for other in (["--null-share", "1.0"], ["--seed", "5"], ["--noise", "JT=0.001"]):
        assert main([*base, *other, "--out", str(out)]) == 2
        assert "holds another campaign" in _err(capsys)
    pd.testing.assert_frame_equal(pd.read_parquet(out), before)
    assert main([*base, "--cases", "3", "--out", str(out)]) == 0  # more cases: same campaign
    assert pd.read_parquet(out)["key"].nunique() == 3
    assert main([*base, "--null-share", "1.0", "--force", "--out", str(out)]) == 0
    assert pd.read_parquet(out)["null_case"].all()
    fresh = tmp_path / "f.parquet"
    for bad in (["--hours", "nan"], ["--noise", "FOO=0.1"], ["--null-share", "2"]):
        assert main([*base[:3], *bad, "--out", str(fresh)]) == 2
        assert not fresh.exists() and not Path(str(fresh) + ".parts").exists()
        _err(capsys)
    assert main(["campaign", "report", str(tmp_path / "c.parquet")]) == 0
    capsys.readouterr()
    sim = tmp_path / "sim.parquet"
    read_record(run).write(sim)
    assert main(["campaign", "report", str(sim)]) == 2
    assert "not a campaign file" in _err(capsys)


def test_27_concurrent_writers_never_mix_and_existing_outputs_are_refused(tmp_path, run, capsys):
    rec = read_record(run)
    a = mpmkit.data.Record(rec.time, rec.u, rec.y, rec.r, rec.model, {**rec.meta, "seed": 1})
    b = mpmkit.data.Record(rec.time, rec.u + 1, rec.y, rec.r, rec.model, {**rec.meta, "seed": 2})
    target = tmp_path / "same.parquet"
    for _ in range(5):
        threads = [threading.Thread(target=r.write, args=(target,)) for r in (a, b)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        back = read_record(target)
        # one of the two records, written whole (parquet keeps float64 exactly)
        assert np.allclose(back.u, (a if back.meta["seed"] == 1 else b).u)
    assert not list(tmp_path.glob("*.part"))
    with pytest.raises(SettingsError, match="exists"):
        a.write(target, force=False)
    out = tmp_path / "o.csv"
    out.write_text("keep")
    assert main(["simulate", "--hours", "0.1", "--out", str(out)]) == 2
    assert "exists" in _err(capsys) and out.read_text() == "keep"
    folder = tmp_path / "dd.csv"
    folder.mkdir()
    assert main(["simulate", "--hours", "0.1", "--out", str(folder)]) == 2
    assert "is a folder" in _err(capsys)
    assert not list(tmp_path.glob(".*part"))


def test_28_only_the_needed_columns_are_read(tmp_path, run):
    rec = read_record(run)
    df = rec.to_pandas()
    extra = {f"other_{k}": np.arange(len(df), dtype=float) for k in range(200)}
    df = pd.concat([df, pd.DataFrame(extra)], axis=1)
    table = pa.Table.from_pandas(df, preserve_index=False)
    path = tmp_path / "wide.parquet"
    pq.write_table(table.replace_schema_metadata({"mpmkit": json.dumps(rec.metadata())}), path)
    import mpmkit.data._files as files

    seen = []
    real = files._parquet_column

    def spy(pf, name):
        seen.append(name)
        return real(pf, name)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(files, "_parquet_column", spy)
        back = read_record(path)
    assert sorted(seen) == sorted({"time", "FH", "FC", "TT", "LT", "TT_SP", "LT_SP"})
    assert np.array_equal(back.y, rec.y)
    assert np.array_equal(back.u, rec.u) and np.array_equal(back.r, rec.r)


# -- the classes behind the items: cases an independent review tried -------------------
def test_more_hostile_inputs_are_refused_or_said(tmp_path, run, plant, capsys):
    out = tmp_path / "x.csv"
    base = ["simulate", "--model", str(plant), "--hours", "1", "--out", str(out)]
    for bad in (["--step-to", "nan"], ["--step-to", "1e308"]):
        assert main([*base, "--excitation", "step", *bad]) == 2
        assert "step_to" in _err(capsys) and not out.exists()
    assert main([*base, "--dither", "TT=1e300"]) == 2
    assert "exceeds the CV's whole range" in _err(capsys)
    assert main([*base, "--noise", "FOO=1"]) == 2
    assert "--noise: noise for 'FOO'" in _err(capsys)
    f = _model_file(tmp_path, "", "", "\n[mpc]\nq = [1.0, 1.0, 1.0]\n")
    assert main(["simulate", "--model", str(f), "--hours", "1", "--out", str(out)]) == 2
    lines = f.read_text().splitlines()
    assert f"m.toml:{lines.index('q = [1.0, 1.0, 1.0]') + 1}: [mpc] q has 3 value(s)" in _err(
        capsys
    )
    assert main(["diagnose", str(run), "--confidence", "0.9999999999999999"]) == 2
    _err(capsys)
    # a boolean column with a null is still a boolean column
    rec = read_record(run)
    df = rec.to_pandas()
    flags = [True, False] * (len(df) // 2)
    flags[3] = None
    df["FH"] = pd.Series(flags, dtype=object)
    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = json.dumps(rec.metadata())
    pq.write_table(table.replace_schema_metadata({"mpmkit": meta}), tmp_path / "bn.parquet")
    with pytest.raises(DataError, match="true/false"):
        read_record(tmp_path / "bn.parquet")


def test_csv_shapes_a_historian_writes(tmp_path, run, plant):
    model = load_model(plant).model
    lines = run.read_text().splitlines()[1:]  # no metadata: the header is line 1
    # a blank line: the next lines keep their numbers in messages
    blank = [*lines[:100], "", *lines[100:]]
    cells = blank[101].split(",")
    cells[2] = "abc"
    blank[101] = ",".join(cells)
    f = tmp_path / "blank.csv"
    f.write_text("\n".join(blank) + "\n")
    with pytest.raises(DataError, match=r", line 102: non-numeric value 'abc'"):
        read_record(f, model=model)
    # a trailing comma on every data row (a spreadsheet's export) shifts nothing
    f = tmp_path / "comma.csv"
    f.write_text("\n".join([lines[0], *(ln + "," for ln in lines[1:])]) + "\n")
    assert np.array_equal(read_record(f, model=model).y, read_record(run).y)
    # semicolons: said as such
    f = tmp_path / "semi.csv"
    f.write_text("\n".join(ln.replace(",", ";") for ln in lines) + "\n")
    with pytest.raises(DataError, match="is the file comma-separated"):
        read_record(f, model=model)
    # an empty metadata object still marks the metadata line
    f = tmp_path / "empty-meta.csv"
    f.write_text("# mpmkit-meta: {}\n" + "\n".join(lines) + "\n")
    assert read_record(f, model=model).n_samples == len(lines) - 1
    # one CV's set-point without the other's (a CV held within its limits has none): the
    # other's is used, the missing one is its operating point, and said (all set-points
    # used to be dropped, which withheld rows whose set-point did move)
    df = pd.read_csv(run, skiprows=1).drop(columns=["TT_SP"])
    f = tmp_path / "one-sp.csv"
    df.to_csv(f, index=False)
    with pytest.warns(UserWarning, match=r"no set-point column for TT: taken as constant"):
        r = read_record(f, model=model).r
    np.testing.assert_array_equal(r[:, 0], 40.0)
    np.testing.assert_allclose(r[:, 1], df["LT_SP"].to_numpy())  # the file's values (1e-7)


def test_campaign_files_are_guarded(tmp_path, run, capsys):
    out = tmp_path / "c.parquet"
    base = ["campaign", "--cases", "1", "--hours", "1", "--workers", "1", "--quiet"]
    sim = tmp_path / "sim.parquet"
    read_record(run).write(sim)
    assert main([*base, "--force", "--out", str(sim)]) == 2  # not a campaign: kept
    assert "not a campaign file" in _err(capsys) and read_record(sim).n_samples > 0
    assert main([*base, "--out", str(out)]) == 0
    table = pq.read_table(out)
    meta = {**table.schema.metadata, b"mpmkit-campaign": b"{oops"}
    pq.write_table(table.replace_schema_metadata(meta), out)
    assert main([*base, "--out", str(out)]) == 2
    assert "campaign signature is not valid JSON" in _err(capsys)


# -- what a new user met on a plant of their own (an independent trial) ----------------
def test_a_historian_export_uses_the_model_files_horizon(tmp_path, run, capsys):
    from mpmkit.detection import Tolerances, pole_limit

    f = tmp_path / "h40.toml"
    f.write_text(PLANT + "\n[mpc]\nhorizon = 40\n")
    bare = tmp_path / "bare.csv"
    pd.read_csv(run, skiprows=1).to_csv(bare, index=False)  # no metadata, no tuning
    js = tmp_path / "h.json"
    assert main(["diagnose", str(bare), "--model", str(f), "--json", str(js)]) == 0
    want = pole_limit(1.0, Tolerances(horizon_samples=40))
    # one formula, written to JSON with repr: round-off only
    assert json.loads(js.read_text())["pole_limit"] == pytest.approx(want, rel=1e-12)


def test_a_missing_time_column_lists_the_files_columns(tmp_path, run, plant):
    df = pd.read_csv(run, skiprows=1).rename(columns={"time": "Timestamp"})
    f = tmp_path / "ts.csv"
    df.to_csv(f, index=False)
    with pytest.raises(
        DataError, match=r"no time column 'time'; the file's columns are Timestamp"
    ):
        read_record(f, model=load_model(plant).model)


def test_design_json_to_stdout_and_a_cv_without_noise_is_said(plant, capsys):
    args = ["design", "--model", str(plant), "--noise", "TT=0.05", "--hours", "2", "--json", "-"]
    assert main(args) == 0
    out = capsys.readouterr()
    assert set(json.loads(out.out)) == {"paper_dither", "excitation"}
    assert "no --noise σ for LT" in out.err and "Predicted after 2 h" in out.err


def test_warnings_are_printed_once(tmp_path, run, plant, capsys):
    # a file without metadata: the estimator's warm-up note goes in the table's notes and
    # the data's gap note to stderr, each once
    lines = run.read_text().splitlines()[1:]
    cut = tmp_path / "cut.csv"
    cut.write_text("\n".join(lines[:150] + lines[170:]) + "\n")
    assert main(["diagnose", str(cut), "--model", str(plant)]) == 0
    out = capsys.readouterr()
    both = out.out + out.err
    assert both.count("are a warm-up, left out") == 1
    assert both.count("jump(s) in time") == 1


def test_simulate_names_the_noise_it_added_and_a_scenario_for_another_model(
    tmp_path, plant, capsys
):
    """A partial --noise says which CVs stay clean; the mill's built-in scenario on another
    model says it is the wrong model's, not only that a CV is missing (a new user's
    trial: 'output PSE is not in model reactor' did not say why)."""
    out = tmp_path / "n.parquet"
    model = load_model(plant).model
    first = model.outputs[0].name
    args = ["simulate", "--model", str(plant), "--hours", "1", "--out", str(out)]
    assert main([*args, "--scenario", "none", "--noise", f"{first}=0.01"]) == 0
    text = capsys.readouterr().out
    clean = [v.name for v in model.outputs[1:]]
    assert f"measurement noise σ: {first}=0.01" in text
    assert f"none on {', '.join(clean)} (not in --noise)" in text
    assert main([*args, "--scenario", "paper", "--force"]) == 2
    assert "written for another model" in capsys.readouterr().err


def test_write_model_keeps_the_files_forms_and_tag_map(tmp_path, plant, run, capsys):
    """The corrected model of a file written in gain/time-constant/delay form with a
    [columns] map reads like it: unchanged elements in their form, the tag map kept, and
    the same model loaded back (a new user found every element turned into k/α/θ)."""
    out = tmp_path / "corrected.toml"
    args = ["diagnose", str(run), "--model", str(plant), "--write-model", str(out)]
    assert main(args) == 0
    capsys.readouterr()
    text = out.read_text(encoding="utf-8")
    assert text.count("time_constant = ") == 4 and "alpha =" not in text  # none changed
    assert '"TI-1.PV" = "TT"' in text
    back, given = load_model(out), load_model(plant)
    assert back.columns == given.columns
    for i, j, e in given.model.G:
        if e is not None:
            np.testing.assert_allclose(
                [back.model.G[i, j].k, back.model.G[i, j].alpha, back.model.G[i, j].theta],
                [e.k, e.alpha, e.theta],
                # unchanged elements written back as gain/τ/θ with 15 significant
                # digits and read again: round-off of the conversion, ~1e-15
                rtol=1e-12,
            )


@pytest.fixture
def noisy(tmp_path, plant, capsys):
    """A 24 h dithered run of the tank plant with measurement noise, as a table."""
    out = tmp_path / "noisy.csv"
    args = ["simulate", "--model", str(plant), "--hours", "24", "--noise", "TT=0.02,LT=0.05"]
    assert main([*args, "--seed", "3", "--out", str(out)]) == 0
    capsys.readouterr()
    df = pd.read_csv(out, skiprows=1)
    df.attrs["meta"] = out.read_text().splitlines()[0]
    return df


def _write(path: Path, df: pd.DataFrame, meta: str) -> Path:
    """The table as the simulator writes it: its metadata line, then the CSV."""
    path.write_text(meta + "\n" + df.to_csv(index=False))
    return path


def test_29_a_stuck_sensor_is_a_gap_and_a_quantised_one_is_left_alone(tmp_path, noisy):
    """A CV held at one value for 4 h of a noisy day (a stuck transmitter, a historian
    hold) gave a wrong direction with a narrow interval on a 2 × 3 plant. A live
    measurement never repeats a value for 10 samples: the hold becomes a gap, said with
    the column, the value and the line. A CV logged to 0.1 % repeats all the time and is
    left alone (its steps cannot tell a hold from a flat stretch)."""
    stuck = noisy.copy()
    stuck.loc[300:539, "LT"] = stuck.loc[300, "LT"]  # 240 samples of 1 min
    f = _write(tmp_path / "stuck.csv", stuck, noisy.attrs["meta"])
    with pytest.warns(mpmkit.data.DataWarning) as got:
        rec = read_record(f)
    said = " ".join(str(w.message) for w in got)
    value = f"{stuck.loc[300, 'LT']:g}"
    assert f"column 'LT' holds one value ({value}) for 239 row(s) from line 304" in said
    assert "treated as a gap" in said
    assert len(rec.segments) == 2 and len(rec.time) == len(noisy) - 239
    coarse = noisy.copy()
    coarse["LT"] = coarse["LT"].round(0)
    coarse.loc[300:539, "LT"] = coarse.loc[300, "LT"]
    g = _write(tmp_path / "coarse.csv", coarse, noisy.attrs["meta"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", mpmkit.data.DataWarning)
        assert len(read_record(g).time) == len(noisy)
    # an analyser that holds each reading for 12 samples holds again and again: its own
    # sampling, not a stuck sensor (it had shattered the record into 120 segments)
    held = noisy.copy()
    held["LT"] = held["LT"].to_numpy()[(np.arange(len(held)) // 12) * 12]
    h = _write(tmp_path / "held.csv", held, noisy.attrs["meta"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", mpmkit.data.DataWarning)
        assert len(read_record(h).segments) == 1


def test_30_a_column_in_another_unit_is_refused_and_one_off_its_limits_is_warned(tmp_path, noisy):
    """A level logged as a fraction (0.5) against a model in % (limits [20, 80]) fitted
    a gain ratio of 0.01 with a narrow interval: `lower`, from a unit. Its median lies
    far outside the limits: refused, naming the column, the median and the unit. A CV
    run a little outside its limits (median 85 %) is used, with a warning."""
    frac = noisy.assign(LT=noisy["LT"] / 100)
    f = _write(tmp_path / "frac.csv", frac, noisy.attrs["meta"])
    with pytest.raises(DataError, match=r"column 'LT': median 0\.5\d* lies outside the limits "):
        read_record(f)
    with pytest.raises(DataError, match=r"logged in another unit than the model's %"):
        read_record(f)
    high = noisy.assign(LT=noisy["LT"] + 35)
    g = _write(tmp_path / "high.csv", high, noisy.attrs["meta"])
    with pytest.warns(mpmkit.data.DataWarning, match=r"column 'LT': median 8\d\.\d+ lies outside"):
        read_record(g)
    # a flow in another unit can land inside the limits (here 8× too small): far
    # from the operating point it is warned of (it gave wrong directions silently)
    slow = _write(tmp_path / "ls.csv", noisy.assign(FH=noisy["FH"] / 8), noisy.attrs["meta"])
    with pytest.warns(
        mpmkit.data.DataWarning, match=r"column 'FH': median 6\.\d+ lies 4\d% of its range"
    ):
        read_record(slow)
    # CV limits are soft: a temperature run 2.5 °C above tight limits [39, 41] is warned
    # of, not refused as another unit (42.5/40 is no unit's factor)
    tight = tmp_path / "tight.toml"
    tight.write_text(
        PLANT.replace("low = 30.0", "low = 39.0").replace("high = 50.0", "high = 41.0")
    )
    hot = _write(tmp_path / "hot.csv", noisy.assign(TT=noisy["TT"] + 2.5), noisy.attrs["meta"])
    with pytest.warns(mpmkit.data.DataWarning, match=r"column 'TT': median 42\.\d+ lies outside"):
        read_record(hot, model=load_model(str(tight)).model)


def test_31_a_dead_cv_leaves_its_row_inconclusive_and_says_so(tmp_path, noisy, capsys):
    """A CV column constant over the whole file crashed the diagnosis with "k=0 is not
    an element" (its fitted gains were exactly 0). Its row is inconclusive, the note
    names the CV, and the other row is diagnosed as before."""
    dead = noisy.assign(LT=50.0)
    f = _write(tmp_path / "dead.csv", dead, noisy.attrs["meta"])
    js = tmp_path / "d.json"
    assert main(["diagnose", str(f), "--json", str(js)]) == 0
    doc = json.loads(js.read_text())
    assert any("CV LT never changes over the record" in n for n in doc["warnings"])
    rows = {(c["output"], c["input"]): c for c in doc["channels"]}
    assert all(rows[("LT", u)]["mismatch"] == "inconclusive" for u in ("FH", "FC"))
    assert all(rows[("TT", u)]["gain"]["ratio"] is not None for u in ("FH", "FC"))


def test_32_day_first_dates_are_read_day_first(tmp_path, plant, noisy):
    """ "01/03/2024 06:00" is 1 March in most of the world. Read month first, the new day
    became a new month (a jump that split the record), and a record crossing the 12th
    ran backwards ("time decreases"). The reading whose time runs forward evenly is
    taken, and said when the dates alone do not tell; dates in both orders are refused."""
    model = load_model(str(plant)).model

    def stamped(start: str, name: str, form: str = "%d/%m/%Y %H:%M:%S") -> Path:
        t0 = pd.Timestamp(start)
        df = noisy.drop(columns="time")
        df.insert(
            0, "Timestamp", [(t0 + pd.Timedelta(minutes=k)).strftime(form) for k in noisy["time"]]
        )
        f = tmp_path / name
        f.write_text(df.to_csv(index=False))
        return f

    within = stamped("2024-03-01 06:00", "within.csv")  # 1 → 2 March: both readings parse
    with pytest.warns(mpmkit.data.DataWarning, match=r"read day first \(DD/MM/YYYY\): read "):
        rec = read_record(within, model=model, time_column="Timestamp")
    assert len(rec.segments) == 1 and len(rec.time) == len(noisy)
    across = stamped("2024-03-12 12:00", "across.csv")  # the 13th says day first
    with warnings.catch_warnings():
        warnings.simplefilter("error", mpmkit.data.DataWarning)
        rec = read_record(across, model=model, time_column="Timestamp")
    assert len(rec.segments) == 1 and len(rec.time) == len(noisy)
    # US dates with UTC offsets across the spring change (10 March 2024): both readings
    # parse, and the day-first trial must compare them in UTC (it failed on the offsets)
    us = noisy.drop(columns="time")
    t0 = pd.Timestamp("2024-03-09 12:00", tz="America/New_York")
    us.insert(
        0,
        "Timestamp",
        [(t0 + pd.Timedelta(minutes=k)).strftime("%m/%d/%Y %H:%M:%S%z") for k in noisy["time"]],
    )
    spring = tmp_path / "us.csv"
    spring.write_text(us.to_csv(index=False))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rec = read_record(spring, model=model, time_column="Timestamp")
    assert len(rec.segments) == 1 and len(rec.time) == len(noisy)
    mixed = across.read_text().replace("13/03/2024 00:00:00", "03/13/2024 00:00:00")
    across.write_text(mixed)
    with pytest.raises(DataError, match=r"put the day first and others such as '03/13/2024"):
        read_record(across, model=model, time_column="Timestamp")


def test_33_a_numeric_time_column_says_which_unit_it_was_read_in(tmp_path, plant, noisy):
    """Numbers in the time column are read in the model's time unit unless told: a file
    counting seconds against a model in minutes looked sampled every 60 min (refused as
    slower than the model), one counting hours looked 60 × too fast (averaged into a
    record 60 × too short, all inconclusive, unexplained; since a new user's 10 days ran
    as 216 samples of nonsense ratios, it is refused too). Both messages say how the
    numbers were read and name --time-unit (the second, the one that fits)."""
    model = load_model(str(plant)).model
    for factor, name in ((60.0, "sec"), (1 / 60, "hours")):
        df = noisy.assign(t=noisy["time"] * factor).drop(columns="time")
        f = tmp_path / f"{name}.csv"
        f.write_text(df.to_csv(index=False))
        said = r"numbers in time column 't' are read in min, the model's time unit.*--time-unit"
        if factor > 1:
            with pytest.raises(DataError, match=said):
                read_record(f, model=model, time_column="t")
        else:
            with pytest.raises(DataError, match=r"read in the model's unit \(min\).*60 of "
                               r"them.*--time-unit h would make"):  # fmt: skip
                read_record(f, model=model, time_column="t")
        rec = read_record(f, model=model, time_column="t", time_unit="s" if factor > 1 else "h")
        assert len(rec.time) == len(noisy)


def test_34_unmapped_set_points_are_named_and_the_models_map_is_quiet_on_its_own_files(
    tmp_path, plant, run, capsys
):
    """A historian file whose set-point tags are not mapped lost its set-points without a
    word, which changed verdicts (a row withheld for "no set-point moves"): the unused
    columns are named with the flag that maps them. The model file's own [columns] map
    is a default: on a file that already names the model's variables (the simulator's)
    it is not warned of tag by tag."""
    df = pd.read_csv(run, skiprows=1).rename(
        columns={"TT": "TI-1.PV", "TT_SP": "TI-1.SP", "LT_SP": "LI-2.SP"}
    )
    f = tmp_path / "hist.csv"
    df.to_csv(f, index=False)
    js = tmp_path / "h.json"
    assert main(["diagnose", str(f), "--model", str(plant), "--json", str(js)]) == 0
    notes = json.loads(js.read_text())["warnings"]
    said = [n for n in notes if "are not used" in n]
    assert said and "TI-1.SP, LI-2.SP" in said[0] and "--column TAG=TT_SP" in said[0]
    args = ["--column", "TI-1.SP=TT_SP", "--column", "LI-2.SP=LT_SP"]
    js2, js3 = tmp_path / "m.json", tmp_path / "o.json"
    assert main(["diagnose", str(f), "--model", str(plant), *args, "--json", str(js2)]) == 0
    assert not [n for n in json.loads(js2.read_text())["warnings"] if "not used" in n]
    capsys.readouterr()
    assert main(["diagnose", str(run), "--model", str(plant), "--json", str(js3)]) == 0
    assert not [n for n in json.loads(js3.read_text())["warnings"] if "mapped tag" in n]
    assert "deprecated" not in _err(capsys)


def test_35_an_unknown_time_unit_and_a_change_after_the_run_are_said(tmp_path, plant, capsys):
    """`time_unit = "fortnight"` loaded, and failed later in `simulate` naming no file; a
    scenario change starting after the run's end gave a run of the unchanged plant
    without a word."""
    bad = tmp_path / "fortnight.toml"
    bad.write_text(PLANT.replace('time_unit = "min"', 'time_unit = "fortnight"'))
    assert main(["model", "show", str(bad)]) == 2
    assert f"{bad}:2: time_unit = 'fortnight' is not a time unit the tool knows" in _err(capsys)
    late = _scenario(tmp_path, 'gain = 1.3\nstart = "30h"\n')
    out = tmp_path / "late.parquet"
    args = ["simulate", "--model", str(plant), "--scenario", str(late), "--hours", "2"]
    assert main([*args, "--out", str(out)]) == 0
    assert "the change of TT/FH starts at 1800 min, after the run's 120 min" in _err(capsys)


def test_36_write_model_keeps_a_sums_parts_and_comments_it_once(tmp_path, capsys):
    """`--write-model` counted one [[element]] table per channel, but a sum writes one per
    part: on any model with a sum it crashed (IndexError, exit 70). The file it writes
    holds the re-identified sum with both parts, its comment once, before its first."""
    lead = '\n[[element]]\noutput = "TT"\ninput = "FH"\nk = -0.05\nalpha = 1.0\ntheta = 1.0\n'
    f = tmp_path / "sum.toml"
    f.write_text(PLANT.replace("[[element]]", lead.strip("\n") + "\n\n[[element]]", 1))
    model = load_model(str(f)).model
    assert len(model.G[0, 0].parts) == 2
    scen = _scenario(tmp_path, "gain = 1.3\n")
    run = tmp_path / "s.parquet"
    args = ["simulate", "--model", str(f), "--scenario", str(scen), "--hours", "48"]
    # seed 1: on seed 0 the element-form test withholds row TT (a 1 % test, 1 row in 40)
    assert main([*args, "--noise", "TT=0.01,LT=0.02", "--seed", "1", "--out", str(run)]) == 0
    out = tmp_path / "fixed.toml"
    strict = ["--tolerance", "strict"]  # a 30 % gain is beyond ±5 %, not beyond TT/FH's band
    assert main(["diagnose", str(run), "--write-model", str(out), *strict]) == 0
    assert "TT/FH" in capsys.readouterr().out
    fixed = load_model(str(out)).model.G[0, 0]
    assert len(fixed.parts) == 2
    gains = [p.k / q.k for p, q in zip(fixed.parts, model.G[0, 0].parts, strict=True)]
    # every part scaled by one fitted ρ (written with 15 digits: equal to 1e-12); ρ itself
    # from 48 h of noisy data, its 95 % interval ~±2 %: 5 % (a 1.0, no change, fails)
    assert gains == pytest.approx([gains[0]] * 2, rel=1e-12)
    assert gains[0] == pytest.approx(1.3, rel=0.05)
    text = out.read_text()
    assert text.count("# re-identified from data") == 1


def test_37_a_given_column_map_wins_over_the_model_files_and_its_absent_tags_are_said(
    tmp_path, plant, run, capsys
):
    """A --column mapping another tag to a name the model file's [columns] also maps
    failed with "column(s) TT appear twice"; a --column tag absent from the file was
    ignored without a word when the model file's map supplied the name."""
    df = pd.read_csv(run, skiprows=1).rename(columns={"TT": "TI-1.PV"})
    df["TI-9.PV"] = df["TI-1.PV"] + 0.01
    f = tmp_path / "two.csv"
    df.to_csv(f, index=False)
    model = load_model(str(plant))
    rec = read_record(
        f, model=model.model, columns={"TI-9.PV": "TT"}, default_columns=model.columns
    )
    np.testing.assert_allclose(rec.y[:, 0], df["TI-9.PV"].to_numpy())  # the file's values
    with pytest.warns(mpmkit.data.DataWarning, match=r"mapped tag 'NOPE\.PV' is not in the file"):
        with pytest.raises(DataError, match=r"missing column\(s\) TT \(mapped from 'NOPE\.PV'"):
            read_record(
                f, model=model.model, columns={"NOPE.PV": "TT"}, default_columns=model.columns
            )


def test_38_local_times_across_the_autumn_clock_change_name_the_cause(tmp_path, plant, noisy):
    """Naive local timestamps across the autumn change run back an hour: the error said
    only "time decreases at line 902"; it now says by how much and the likely cause."""
    t0 = pd.Timestamp("2024-10-26 15:00", tz="Europe/Berlin")
    df = noisy.drop(columns="time")
    local = [(t0 + pd.Timedelta(minutes=k)).strftime("%Y-%m-%d %H:%M:%S") for k in noisy["time"]]
    df.insert(0, "Timestamp", local)
    f = tmp_path / "local.csv"
    f.write_text(df.to_csv(index=False))
    model = load_model(str(plant)).model
    with pytest.raises(
        DataError, match=r"time decreases at line \d+ \(.*\), by 59 min .*clock change"
    ):
        read_record(f, model=model, time_column="Timestamp")


def test_a_malformed_time_is_named_on_its_own_line_not_the_next(tmp_path, plant, noisy):
    """An appended row whose time leaps to 1e9 made the next row "decrease": the error
    named only the next line and suggested a clock change. It names both, and the
    leaping line as the likely culprit."""
    f = tmp_path / "leap.csv"
    df = noisy.copy()
    df.loc[10, "time"] = 1e9  # row 10 is line 12 (the header is line 1)
    f.write_text(df.to_csv(index=False))
    model = load_model(str(plant)).model
    with pytest.raises(
        DataError, match=r"at line 13 .* from line 12 \(1e\+09 .*\) \(line 12 leaps ahead"
    ):
        read_record(f, model=model)


def test_mpmkit_diagnose_takes_a_record_or_its_file_and_runs_the_null(tmp_path):
    """`mpmkit.diagnose` is the library's front door: a record or a data file, the methods
    by name, partial correlation tested against the simulator's closed-loop null."""
    from mpmkit.models import wood_berry

    rec = mpmkit.simulate(wood_berry(), "none", "step", seed=0, noise={"XB": 0.015}, hours=12)
    path = rec.write(tmp_path / "wb.parquet")
    from_file = mpmkit.diagnose(path, method="pcc")
    from_record = mpmkit.diagnose(rec, method="pcc")
    assert isinstance(from_file, mpmkit.Diagnosis) and from_file.pmr is None
    assert from_file.pcc.null is not None  # the record has set-points and tuning: a null ran
    np.testing.assert_array_equal(from_file.pcc.corr, from_record.pcc.corr)
    with pytest.raises(mpmkit.SettingsError, match="method="):
        mpmkit.diagnose(rec, method="pmv")


def test_a_pole_horizon_set_to_20_is_kept_on_a_loop_with_another():
    """The pole tolerance's horizon is the settings' when set (20 included), else the MPC's
    own (Wood–Berry's tuning: 40), else the paper's 20."""
    import dataclasses

    from mpmkit.detection import PMRSettings, Tolerances, estimate_pmr
    from mpmkit.models import wood_berry

    rec = mpmkit.simulate(wood_berry(), "none", "step", hours=5)
    assert rec.tuning.horizon == 40

    def horizon(record, settings=None):
        return estimate_pmr(record, settings).settings.tolerances.horizon_samples

    assert horizon(rec) == 40
    assert horizon(rec, PMRSettings(tolerances=Tolerances(horizon_samples=20))) == 20
    assert horizon(dataclasses.replace(rec, tuning=None, tuning_source=None)) == 20
