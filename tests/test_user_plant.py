"""The user's own plant: model files, historian exports, and errors that name the problem."""

import json
import warnings

import numpy as np
import pandas as pd
import pytest

import mpmkit
from mpmkit.cli import main
from mpmkit.data import DataWarning, read_record
from mpmkit.detection import estimate_pmr
from mpmkit.errors import DataError, ModelError
from mpmkit.models import load_model, model_to_toml

HEATER = """
name = "heater"
description = "a 2 x 2 heater: steam and bypass valves, outlet temperature and level"
time_unit = "min"
sample_time = 0.5

[[input]]
name = "STEAM"
unit = "%"
op = 50.0
low = 0.0
high = 100.0

[[input]]
name = "BYPASS"
unit = "%"
op = 30.0
low = 0.0
high = 100.0

[[output]]
name = "TOUT"
unit = "°C"
op = 80.0
low = 60.0
high = 95.0

[[output]]
name = "LEVEL"
unit = "%"
op = 50.0
low = 10.0
high = 90.0

[[element]]
output = "TOUT"
input = "STEAM"
gain = 0.8
time_constant = 6.0
delay = 1.2

[[element]]
output = "TOUT"
input = "BYPASS"
gain = -0.3
time_constant = 3.0
delay = 0.5

[[element]]
output = "LEVEL"
input = "STEAM"
k = 0.01
integrator = true

[[element]]
output = "LEVEL"
input = "BYPASS"
k = -0.02
integrator = true
theta = 0.25

[mpc]
horizon = 30
control_horizon = 5

[columns]
"TI-201.PV" = "TOUT"
"""


@pytest.fixture
def heater_file(tmp_path):
    f = tmp_path / "heater.toml"
    f.write_text(HEATER, encoding="utf-8")
    return f


def test_builtin_mill_as_a_model_file_reads_back_identical(tmp_path, capsys):
    assert main(["model", "show", "mill"]) == 0
    f = tmp_path / "mill.toml"
    f.write_text(capsys.readouterr().out, encoding="utf-8")
    spec = load_model(f)
    assert spec.model == mpmkit.mill()
    assert spec.mpc == {"horizon": 20, "control_horizon": 5}
    # the case study's experiments travel with the file: the JT step to 0.50, the dither
    assert spec.model.experiment == mpmkit.mill().experiment
    exc = mpmkit.Excitation.step()
    assert exc.step_target(spec.model) == ("JT", 0.50)
    assert mpmkit.Excitation().sigmas(spec.model) == {"PSE": 0.001, "JT": 0.001, "SLEV": 0.1}


def test_heater_file_gives_its_elements(heater_file):
    spec = load_model(heater_file)
    m = spec.model
    assert m.input_names == ["STEAM", "BYPASS"] and m.output_names == ["TOUT", "LEVEL"]
    # the file's gain/τ through k/α and back: round-off
    assert m.G[0, 0].static_gain == pytest.approx(0.8, rel=1e-12)
    assert m.G[0, 0].time_constant == pytest.approx(6.0, rel=1e-12)
    assert m.G[1, 0].alpha == 0 and m.G[1, 1].theta == 0.25
    assert spec.columns == {"TI-201.PV": "TOUT"}
    assert load_model(_write(heater_file.parent, model_to_toml(m))).model == m


def _write(folder, text, name="m.toml"):
    f = folder / name
    f.write_text(text, encoding="utf-8")
    return f


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        (("gain = 0.8", "gain = 0.0"), r"heater\.toml:\d+: element TOUT/STEAM: gain = 0"),
        (("delay = 1.2", "delay = -1.2"), r"element TOUT/STEAM: theta=-1.2"),
        (("gain = -0.3", "gain = nan"), r"heater\.toml:\d+: gain = nan is not a finite number"),
        (
            ("time_constant = 6.0", "time_constnt = 6.0"),
            r"heater\.toml:\d+: unknown key 'time_constnt'",
        ),
        (
            ('output = "LEVEL"\ninput = "STEAM"', 'output = "LEVL"\ninput = "STEAM"'),
            r"output 'LEVL' is not one of",
        ),
        (('time_unit = "min"', ""), r"needs time_unit"),
        (("low = 60.0", "low = 99.0"), r"low=99.0 must be below high=95.0"),
        (('"TI-201.PV" = "TOUT"', '"TI-201.PV" = "TEMP"'), r"maps to 'TEMP'"),
    ],
)
def test_invalid_model_files_name_file_line_and_value(tmp_path, change, pattern):
    text = HEATER.replace(*change)
    with pytest.raises(ModelError, match=pattern):
        load_model(_write(tmp_path, text, "heater.toml"))


def test_a_different_plant_simulates_and_diagnoses_end_to_end(heater_file, tmp_path, capsys):
    scen = _write(
        tmp_path, '[[channel]]\noutput = "TOUT"\ninput = "STEAM"\ngain = 1.3\n', "s.toml"
    )
    data = tmp_path / "heater.parquet"
    args = ["simulate", "--model", str(heater_file), "--scenario", str(scen), "--seed", "2"]
    assert main([*args, "--out", str(data)]) == 0
    assert "samples of 30 s" in capsys.readouterr().out
    out = tmp_path / "d.json"
    # the scenario's words are those of the strict tolerances (±5 %)
    assert main(["diagnose", str(data), "--json", str(out), "--tolerance", "strict"]) == 0
    doc = json.loads(out.read_text())
    assert "control" not in doc
    got = {(c["output"], c["input"]): c for c in doc["channels"]}
    assert got[("TOUT", "STEAM")]["mismatch"] == "yes"
    assert got[("TOUT", "STEAM")]["gain"]["verdict"] == "higher"
    # the fitted ratio of a noisy run: its 95 % interval is about ±1 %; 2 %
    assert got[("TOUT", "STEAM")]["gain"]["ratio"] == pytest.approx(1.3, rel=0.02)
    assert all(c["mismatch"] != "yes" for k, c in got.items() if k != ("TOUT", "STEAM"))
    assert doc["time_unit"] == "min"
    # by default the same channel is also costed against the heater's own MPC
    assert main(["diagnose", str(data), "--json", str(out), "--force"]) == 0
    doc = json.loads(out.read_text())
    assert doc["control"]["verdict"] in ("matters", "harmless", "inconclusive")
    steam = next(c for c in doc["channels"] if (c["output"], c["input"]) == ("TOUT", "STEAM"))
    assert steam["control"]["verdict"] in ("matters", "harmless", "inconclusive")
    assert steam["control"]["cost_increase"] is not None


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    """The paper run as a historian would export it: timestamps, tag names, no metadata."""
    rec = mpmkit.simulate(scenario="paper", seed=7)
    df = rec.to_pandas()
    df["time"] = pd.Timestamp("2026-03-01 06:00") + pd.to_timedelta(df["time"], unit="h")
    df = df.rename(columns={"CFF": "FIC-100.PV", "PSE": "AI-300.PV"})
    return rec, df


COLS = {"FIC-100.PV": "CFF", "AI-300.PV": "PSE"}


def test_historian_export_with_timestamps_and_tag_map_gives_the_same_verdicts(
    export, tmp_path, mill
):
    rec, df = export
    path = tmp_path / "export.csv"
    df.to_csv(path, index=False)
    back = read_record(path, model=mill, columns=COLS)
    # a CSV round trip (pandas writes repr digits, time stamps re-read as hours): round-off
    np.testing.assert_allclose(back.time, rec.time, atol=1e-9)
    np.testing.assert_allclose(back.u, rec.u, rtol=1e-9)
    ours = [c["gain"]["verdict"] for c in estimate_pmr(back).channels()]
    assert ours == [c["gain"]["verdict"] for c in estimate_pmr(rec).channels()]


def test_faster_data_are_averaged_onto_the_model_grid(tmp_path, mill):
    t = np.arange(0, 3600 * 0.5, 1.0)  # 30 min at 1 s
    df = pd.DataFrame({"time": t})
    for v in (*mill.inputs, *mill.outputs):
        df[v.name] = v.op + 0.001 * v.range * np.sin(t / 300.0)
    path = tmp_path / "fast.csv"
    df.to_csv(path, index=False)
    with pytest.warns(DataWarning, match="averaged blocks of 10"):
        rec = read_record(path, model=mill, time_unit="s")
    assert rec.n_samples == 180
    assert rec.u[0, 1] == pytest.approx(df["MFO"].iloc[:10].mean(), rel=1e-12)  # a mean of 10


def test_faster_data_with_a_gap_are_averaged_piece_by_piece(tmp_path, mill):
    # a blank row splits 1-s data in two pieces; each is averaged in blocks of 10 from its
    # own first row (a part block at a piece's end is dropped), in Parquet as in CSV
    t = np.arange(0, 1800, 1.0)
    df = pd.DataFrame({"time": t})
    for v in (*mill.inputs, *mill.outputs):
        df[v.name] = v.op + 0.001 * v.range * np.sin(t / 300.0 + len(df.columns))
    df.loc[605, "SLEV"] = np.nan
    for path in (tmp_path / "fast.csv", tmp_path / "fast.parquet"):
        df.to_csv(path, index=False) if path.suffix == ".csv" else df.to_parquet(path)
        with pytest.warns(DataWarning, match="averaged blocks of 10"):
            rec = read_record(path, model=mill, time_unit="s")
        assert rec.segments == (0, 60) and rec.n_samples == 60 + 119
        # means of 10 values read back exactly (parquet, CSV with repr digits): round-off
        assert rec.u[59, 0] == pytest.approx(df["CFF"].iloc[590:600].mean(), rel=1e-12)
        assert rec.y[60, 2] == pytest.approx(df["SLEV"].iloc[606:616].mean(), rel=1e-12)
        assert rec.time[60] == pytest.approx(606 / 3600, rel=1e-12)


def test_gaps_split_the_record_and_pmr_averages_over_segments(export, tmp_path, mill):
    _, df = export
    df = df.copy()
    df.loc[10000:10005, "JT"] = np.nan  # a gap of 6 rows
    df = df.drop(index=range(15000, 15100))  # a hole in time
    path = tmp_path / "gaps.parquet"
    df.to_parquet(path)
    with pytest.warns(DataWarning, match="gaps"):
        back = read_record(path, model=mill, columns=COLS)
    assert back.segments == (0, 10000, 10000 + 4994)
    res = estimate_pmr(back)
    assert res.channels()[0]["gain"]["verdict"] == "higher"


def _frame(mill, n=50):
    df = pd.DataFrame({"time": np.arange(n) * mill.sample_time})
    for v in (*mill.inputs, *mill.outputs):
        df[v.name] = v.op
    return df


@pytest.mark.parametrize(
    ("edit", "pattern"),
    [
        (lambda d: d.drop(columns="SFW"), r"missing column\(s\) SFW of model mill; map tags"),
        (lambda d: d.drop(columns="time"), r"no time column 'time'; the file's columns are CFF"),
        (
            lambda d: d.assign(JT=d["JT"].astype(object).where(d.index != 7, "bad")),
            r"column 'JT', line 9: non-numeric value 'bad'",
        ),
        (
            lambda d: d.assign(time=d["time"].where(d.index != 5, d["time"][4])),
            r"duplicate timestamp at line 7",
        ),
        (
            lambda d: d.assign(time=d["time"].where(d.index != 5, d["time"][3])),
            r"time decreases at line 7",
        ),
        (
            lambda d: d.assign(time=d["time"] + np.where(d.index == 20, 0.0005, 0.0)),
            r"non-uniform sampling at line 22",
        ),
        (lambda d: d.assign(time=d["time"] * 2), r"slower than the model's sample time"),
        (lambda d: d.assign(time=d["time"] * 0.4), r"not a whole multiple"),
        (lambda d: d.iloc[:1], r"fewer than 2 rows"),
    ],
)
def test_broken_data_files_name_the_problem(tmp_path, mill, edit, pattern):
    path = tmp_path / "broken.csv"
    edit(_frame(mill)).to_csv(path, index=False)
    with pytest.raises(DataError, match=pattern):
        read_record(path, model=mill)


def test_empty_missing_and_unknown_files(tmp_path, mill):
    with pytest.raises(DataError, match="no such file"):
        read_record(tmp_path / "x.csv", model=mill)
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(DataError, match="file is empty"):
        read_record(tmp_path / "e.csv", model=mill)
    (tmp_path / "h.csv").write_text("time,CFF\n")
    with pytest.raises(DataError, match="no data rows"):
        read_record(tmp_path / "h.csv", model=mill)
    (tmp_path / "x.xlsx").write_text("x")
    with pytest.raises(DataError, match="unknown file type"):
        read_record(tmp_path / "x.xlsx", model=mill)


def test_unmapped_tag_and_too_little_data(tmp_path, mill):
    path = tmp_path / "d.csv"
    _frame(mill).to_csv(path, index=False)
    renamed = tmp_path / "r.csv"
    _frame(mill).rename(columns={"CFF": "FI-7"}).to_csv(renamed, index=False)
    with pytest.raises(
        DataError,
        match=r"missing column\(s\) CFF \(mapped from 'FI-9', which the file does not have\)",
    ):
        read_record(renamed, model=mill, columns={"FI-9": "CFF"})
    rec = read_record(path, model=mill)
    with pytest.raises(DataError, match="too little data for PMR"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            estimate_pmr(rec)


def test_model_and_data_name_mismatch_exits_non_zero(tmp_path, heater_file, capsys):
    data = tmp_path / "mill.csv"
    assert main(["simulate", "--hours", "1", "--out", str(data)]) == 0
    assert main(["diagnose", str(data), "--model", str(heater_file)]) == 2
    err = capsys.readouterr().err
    assert (
        "missing column(s) STEAM, BYPASS, TOUT (mapped from 'TI-201.PV', which the file does "
        "not have), LEVEL of model heater" in err
    )
    assert "Traceback" not in err


def test_a_column_in_another_unit_gives_no_gain_direction(tmp_path):
    """A furnace's FEED logged in kg/s against a model in t/h (1/3.6): its channels fit
    gain ratios 3.6× the plant's, so a TOUT/FEED gain ×0.8 read `higher` 2.86 and a matched
    one `higher` 3.78. The data sit at 0.28× the operating point: the gain directions of
    FEED's channels are withheld, with a note naming FEED; the same export in t/h keeps its
    right `lower`, and the other channels are unchanged."""
    from _plants import FURNACE
    from mpmkit.simulation import ChannelMismatch, Scenario

    path = tmp_path / "furnace.toml"
    path.write_text(FURNACE, encoding="utf-8")
    model = load_model(path).tuned_model()
    sc = Scenario("feed", (ChannelMismatch("TOUT", "FEED", gain=0.8),))
    rec = mpmkit.simulate(model, sc, "dither", hours=48, seed=1,
                          noise={"TOUT": 0.3, "O2": 0.05, "DRAFT": 1.0})  # fmt: skip
    rec.write(tmp_path / "sim.csv")
    d = pd.read_csv(tmp_path / "sim.csv", comment="#")
    d = d.drop(columns=[c for c in d.columns if c.endswith("_SP")])  # a plain export
    d.to_csv(tmp_path / "th.csv", index=False)
    d["FEED"] = d["FEED"] / 3.6
    d.to_csv(tmp_path / "kgs.csv", index=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        right = estimate_pmr(read_record(tmp_path / "th.csv", model=model))
        kgs = estimate_pmr(read_record(tmp_path / "kgs.csv", model=model))
    a = {(c["output"], c["input"]): c for c in right.channels()}
    b = {(c["output"], c["input"]): c for c in kgs.channels()}
    assert a[("TOUT", "FEED")]["gain"]["verdict"] == "lower"  # truth: ×0.8
    # in kg/s its ratio is 3.6 × 0.8 ≈ 2.9: fitted as it is, a wrong 'higher'
    # (10 %: the point is 2.9 against 0.8, a unit factor, not the fit's precision)
    assert b[("TOUT", "FEED")]["gain"]["ratio"] == pytest.approx(3.6 * 0.8, rel=0.1)
    for (o, i), c in b.items():
        if i == "FEED":
            assert c["gain"]["verdict"] == "inconclusive"
        else:
            assert c["gain"]["verdict"] == a[(o, i)]["gain"]["verdict"]
    assert "factor" in b[("TOUT", "FEED")]["reason"]
    said = [w for w in kgs.warnings if w.startswith("FEED's data sit at 0.278×")]
    assert said and "another unit" in said[0]
    assert not [w for w in right.warnings if "sit at" in w]
    # a plant run far from the operating point but within the limits (O₂ at 5.9 % for a
    # model at 3 %, limits 1.5–6) with a gain change unlike the levels' factor (×1.3,
    # not 1.97) keeps its verdict: only a note says where the data sit
    sc = Scenario("air", (ChannelMismatch("O2", "AIR", gain=1.3),))
    rec = mpmkit.simulate(model, sc, "dither", hours=48, seed=1,
                          noise={"TOUT": 0.3, "O2": 0.05, "DRAFT": 1.0})  # fmt: skip
    rec.write(tmp_path / "air.csv")
    d = pd.read_csv(tmp_path / "air.csv", comment="#")
    d = d.drop(columns=[c for c in d.columns if c.endswith("_SP")])
    d["O2"] = d["O2"] + 2.9
    d.to_csv(tmp_path / "o2high.csv", index=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        high = estimate_pmr(read_record(tmp_path / "o2high.csv", model=model))
    c = {(c["output"], c["input"]): c for c in high.channels()}[("O2", "AIR")]
    # a noisy run near a limit: the ratio's 95 % interval ~±3 %; 5 %
    assert c["gain"]["verdict"] == "higher" and c["gain"]["ratio"] == pytest.approx(1.3, rel=0.05)
    assert any(w.startswith("O2's data sit at") and "kept" in w for w in high.warnings)


def test_a_channel_the_model_leaves_out_is_found_not_blamed_on_a_matched_one(tmp_path):
    """The furnace's O₂ also responds to FEED (gain 0.01 %/(t/h), τ 4 min, 2 min dead
    time) where the model has no O2/FEED. Fitted without it, FEED's effect was absorbed by
    matched O2/FUEL, `lower` 0.862 [0.821, 0.903], every residual test passed. The score
    test of the empty channel sees it and the O2 row is withheld, naming O2/FEED; the same
    day on the plant without it keeps the row."""
    import dataclasses

    from _plants import FURNACE

    model_file, plant_file = tmp_path / "model.toml", tmp_path / "plant.toml"
    model_file.write_text(FURNACE, encoding="utf-8")
    extra = '\n[[element]]\noutput = "O2"\ninput = "FEED"\ngain = 0.01\ntime_constant = 4.0\n'
    plant_file.write_text(FURNACE.replace("\n[mpc]", extra + "delay = 2.0\n\n[mpc]"))
    model = load_model(model_file).tuned_model()
    plant = load_model(plant_file).tuned_model()
    assert plant.G[1, 1] is not None and model.G[1, 1] is None
    noise = {"TOUT": 0.3, "O2": 0.05, "DRAFT": 1.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = mpmkit.simulate(plant, "none", "dither", hours=48, seed=4, noise=noise)
        res = estimate_pmr(dataclasses.replace(rec, model=model))
        same = estimate_pmr(mpmkit.simulate(model, "none", "dither", hours=48, seed=4,
                                            noise=noise))  # fmt: skip
    o2 = {r["output"]: r for r in res.rows}["O2"]
    assert o2["omitted_p"]["FEED"] < 1e-4
    said = [w for w in res.warnings if w.startswith("row O2")]
    assert said and "O2/FEED" in said[0] and "no channel" in said[0]
    assert all(c["mismatch"] == "inconclusive" for c in res.channels() if c["output"] == "O2")
    assert {r["output"]: r for r in same.rows}["O2"]["omitted_p"]["FEED"] > 0.01
    assert not [w for w in same.warnings if "no channel" in w]


def test_a_historians_status_text_is_read_as_a_gap_when_named(export, tmp_path, mill):
    """PI and IP.21 exports write 'Bad', 'I/O Timeout' into cells they have no value for:
    refused by default (naming the cell, and how to read it as a gap); with ``missing``
    those cells are gaps, counted in a warning, and any other text is still an error."""
    _, df = export
    df = df.iloc[:3000].copy().astype({"AI-300.PV": object, "FIC-100.PV": object})
    df.loc[1000, "AI-300.PV"] = "Bad"
    df.loc[2000, "FIC-100.PV"] = " I/O Timeout "
    path = tmp_path / "status.csv"
    df.to_csv(path, index=False)
    with pytest.raises(DataError, match=r"non-numeric value ' I/O Timeout ' \(--missing TEXT"):
        read_record(path, model=mill, columns=COLS)
    with pytest.warns(DataWarning, match=r"1 cell\(s\) 'Bad' read as missing"):
        rec = read_record(path, model=mill, columns=COLS, missing=("bad", "i/o timeout"))
    assert len(rec.segment_slices()) == 3  # split at both cells, never interpolated
    assert rec.n_samples == 3000 - 2
    df.loc[2500, "AI-300.PV"] = "1,5"  # a decimal comma is not a status
    df.to_csv(path, index=False)
    with pytest.raises(DataError, match=r"non-numeric value '1,5'"):
        read_record(path, model=mill, columns=COLS, missing=("Bad", "I/O Timeout"))


def test_units_rows_under_the_header_are_skipped_and_set_beside_the_models(export, tmp_path, mill):
    """PI and IP.21 exports write a units row (and sometimes a description row) under the
    tag names. They are skipped with a warning that sets the file's units beside the
    model's, the record is the one without them, and later rows keep the file's line
    numbers in messages."""
    _, df = export
    df = df.iloc[:2000]
    plain = tmp_path / "plain.csv"
    df.to_csv(plain, index=False)
    units = {c: ("" if c == "time" else "unit") for c in df.columns}
    units["FIC-100.PV"] = "m³/h"
    for name, extra in (("one", [units]), ("two", [{c: "text" for c in df.columns}, units])):
        path = tmp_path / f"{name}.csv"
        pd.concat([pd.DataFrame(extra), df.astype(object)]).to_csv(path, index=False)
        with pytest.warns(DataWarning, match=r"skipped \(units or description rows") as got:
            rec = read_record(path, model=mill, columns=COLS)
        assert any("FIC-100.PV 'm³/h' (model: m³/h)" in str(w.message) for w in got)
        ref = read_record(plain, model=mill, columns=COLS)
        # the same numbers read from two files: exact up to round-off (default rtol 1e-7)
        np.testing.assert_allclose(rec.y, ref.y)
        np.testing.assert_allclose(rec.time, ref.time)
    bad = pd.concat([pd.DataFrame([units]), df.astype(object)])
    bad.iloc[500, 2] = "oops"  # data row 500 is line 502 of the file (header, units row)
    bad.to_csv(tmp_path / "bad.csv", index=False)
    with pytest.raises(DataError, match=r"line 502: non-numeric value 'oops'"):
        read_record(tmp_path / "bad.csv", model=mill, columns=COLS)


def test_numbers_with_commas_and_hours_read_as_minutes_are_named_for_what_they_are(tmp_path, mill):
    rec = mpmkit.simulate(mill, "none", "dither", hours=2, seed=0)
    df = rec.to_pandas()
    df["CFF"] = df["CFF"].map(lambda v: f"{v:,.3f}")  # thousands separator: 1,215.945
    df.loc[df.index[:3], "CFF"] = "1,215.945"
    df.to_csv(tmp_path / "sep.csv", index=False)
    with pytest.raises(DataError, match="a decimal comma or a thousands separator"):
        read_record(tmp_path / "sep.csv", model=mill)
    # a 1-min tank record whose time column counts in hours, read in the model's minutes:
    # 60 rows would be averaged into each sample, and 10 days become 4 h of nonsense
    from _plants import PLANT

    (tmp_path / "tank.toml").write_text(PLANT, encoding="utf-8")
    tank = load_model(tmp_path / "tank.toml").tuned_model()
    df = mpmkit.simulate(tank, "none", "dither", hours=10, seed=0).to_pandas()
    df["time"] = np.arange(len(df)) / 60.0  # hours, the file's own count
    df.to_csv(tmp_path / "hours.csv", index=False)
    with pytest.raises(DataError, match=r"--time-unit h would make them about one model"):
        read_record(tmp_path / "hours.csv", model=tank)
    assert read_record(tmp_path / "hours.csv", model=tank, time_unit="h").n_samples == len(df)


def test_a_column_and_a_tag_mapped_to_it_are_both_named(export, tmp_path, mill):
    _, df = export
    df = df.iloc[:500].assign(CFF=df["FIC-100.PV"].iloc[:500])
    df.to_csv(tmp_path / "both.csv", index=False)
    with pytest.raises(DataError, match=r"a column 'CFF' and a column 'FIC-100.PV' that the tag"):
        read_record(tmp_path / "both.csv", model=mill, columns=COLS)
