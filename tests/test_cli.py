"""The command line: files as documented, errors as one line and a non-zero exit."""

import json

import pandas as pd

import mpmkit
from mpmkit.cli import main
from mpmkit.simulation import load_scenario


def test_simulate_writes_named_columns_and_metadata(tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert (
        main(
            [
                "simulate",
                "--hours",
                "0.5",
                "--seed",
                "3",
                "--noise",
                "JT=0.0005",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    first = out.read_text().splitlines()[0]
    meta = json.loads(first.split(": ", 1)[1])
    assert meta["seed"] == 3 and meta["scenario"]["name"] == "paper"
    assert meta["excitation"]["kind"] == "dither" and meta["noise"] == {"JT": 0.0005}
    assert meta["model"]["name"] == "mill"
    df = pd.read_csv(out, skiprows=1)
    assert list(df.columns) == [
        "time",
        "CFF",
        "MFO",
        "SFW",
        "PSE",
        "JT",
        "SLEV",
        "PSE_SP",
        "JT_SP",
        "SLEV_SP",
    ]
    assert len(df) == 180
    assert "wrote" in capsys.readouterr().out


def test_bad_arguments_give_one_line_errors(tmp_path, capsys):
    assert main(["simulate", "--scenario", "nosuch", "--out", str(tmp_path / "x.csv")]) == 2
    assert "neither a built-in" in capsys.readouterr().err
    assert main(["simulate", "--noise", "JT", "--out", str(tmp_path / "x.csv")]) == 2
    assert "NAME=VALUE" in capsys.readouterr().err
    assert main(["simulate", "--noise", "XX=1", "--out", str(tmp_path / "x.csv")]) == 2
    assert "noise for 'XX': not a CV of model mill" in capsys.readouterr().err
    assert main(["simulate", "--out", str(tmp_path / "x.txt"), "--hours", "0.1"]) == 2
    assert ".csv or .parquet" in capsys.readouterr().err


def test_diagnose_needs_no_other_flag_and_writes_json_and_plots(tmp_path, capsys):
    data = tmp_path / "run.parquet"
    assert main(["simulate", "--hours", "20", "--seed", "7", "--out", str(data)]) == 0
    out = tmp_path / "diag.json"
    png = tmp_path / "pmr.png"
    assert main(["diagnose", str(data), "--json", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "PSE/CFF" in text and "SLEV/SFW" in text
    doc = json.loads(out.read_text())
    assert doc["method"] == "pmr"
    assert {(c["output"], c["input"]) for c in doc["channels"]} == {
        (o, i) for o in ("PSE", "JT", "SLEV") for i in ("CFF", "MFO", "SFW")
    }
    c = doc["channels"][0]
    assert c["mismatch"] in ("yes", "no", "inconclusive")
    assert set(c["gain"]) >= {"verdict", "ratio", "ci"}
    assert set(c["dynamics"]) >= {"verdict", "ci"}
    assert set(c["delay"]) >= {"verdict", "difference", "ci"}
    assert png.stat().st_size > 10_000 and (tmp_path / "pmr-phase.png").stat().st_size > 10_000


def test_diagnose_reports_a_missing_file(tmp_path, capsys):
    assert main(["diagnose", str(tmp_path / "none.parquet")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_diagnose_both_methods_json_and_side_by_side_table(tmp_path, capsys):
    data = tmp_path / "step.csv"
    assert main(["simulate", "--excitation", "step", "--seed", "1", "--out", str(data)]) == 0
    out = tmp_path / "both.json"
    strict = ["--tolerance", "strict"]  # the paper's truth table is a strict one
    assert main(["diagnose", str(data), "--method", "both", "--json", str(out), *strict]) == 0
    text = capsys.readouterr().out
    assert "plant-model ratio beside partial correlation" in text
    doc = json.loads(out.read_text())
    assert set(doc) >= {"pmr", "pcc"}
    assert doc["pcc"]["method"] == "pcc"
    c = doc["pcc"]["channels"][0]
    assert set(c) >= {"output", "input", "mismatch", "average_partial_correlation"}
    # a single step teaches the time-domain fit: what it decides must be right
    truth = load_scenario("paper").visible_truth(mpmkit.mill())
    for ch in doc["pmr"]["channels"]:
        want = truth[(ch["output"], ch["input"])]
        for part in ("gain", "dynamics", "delay"):
            got = ch[part]["verdict"]
            assert got == "inconclusive" or got == (want[part] or "none"), (ch, part)
    # but it is no excitation for the spectral estimate: that must say so, not guess
    spectral = tmp_path / "spectral.json"
    assert main(["diagnose", str(data), "--estimator", "spectral", "--json", str(spectral)]) == 0
    doc = json.loads(spectral.read_text())
    assert all(ch["mismatch"] == "inconclusive" for ch in doc["channels"])


def test_duration_takes_a_unit_and_hours_stay_hours(tmp_path, capsys):
    out = tmp_path / "run.parquet"
    assert main(["simulate", "--duration", "30min", "--out", str(out)]) == 0
    assert "simulated 0.5 h (180 samples of 10 s)" in capsys.readouterr().out
    assert main(["simulate", "--duration", "0.25", "--out", str(out), "--force"]) == 0
    assert "simulated 0.25 h (90 samples" in capsys.readouterr().out
    assert main(["simulate", "--duration", "2x", "--out", str(out), "--force"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mpmkit: error: --duration: duration='2x' is not a number")


def test_campaign_report_is_a_subcommand(tmp_path, capsys):
    out = tmp_path / "camp.parquet"
    run = ["campaign", "--cases", "1", "--hours", "2", "--workers", "1", "--quiet"]
    assert main([*run, "--out", str(out)]) == 0
    assert f"1 cases in {out} (0 with errors)" in capsys.readouterr().out
    html = tmp_path / "camp.html"
    assert main(["campaign", "report", str(out), "--html", str(html)]) == 0
    assert "wrote" in capsys.readouterr().out and html.read_text().startswith("<")
    assert main(["campaign", "report", str(tmp_path / "none.parquet")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["campaign", "--cases", "0", "--out", str(out)]) == 2
    assert capsys.readouterr().err.startswith("mpmkit: error: --cases: n_cases=0")


def test_a_unitless_duration_that_makes_a_few_samples_is_warned_of(tmp_path, capsys):
    # Wood–Berry's time unit is the minute: --duration 24 is 24 one-minute samples
    out = tmp_path / "s.parquet"
    assert main(["simulate", "--model", "wood-berry", "--duration", "24", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "--duration 24 is in the model's time unit (min): 24 samples" in err
    assert main(["simulate", "--model", "wood-berry", "--duration", "24h", "--out", str(out),
                 "--force"]) == 0  # fmt: skip
    assert "samples; give a unit" not in capsys.readouterr().err
