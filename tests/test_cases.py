"""A plant is one folder under `mpmkit.cases`: the registry finds it, and the command line
runs it by the names it brings (`mpmkit/cases/tiny/`, a 2×2 first-order-plus-delay test
plant with a mismatch)."""

import json

from mpmkit.cases import cases, find_model, find_scenario
from mpmkit.cli import main


def test_the_tiny_plant_is_listed_by_the_registry():
    assert "tiny" in [c.name for c in cases()]
    assert find_model("tiny")().name == "tiny"
    assert find_scenario("tiny-drift")().name == "tiny-drift"


def test_the_tiny_plant_simulates_and_diagnoses_through_the_cli_by_name(tmp_path, capsys):
    assert main(["model", "show", "tiny"]) == 0
    assert 'name = "tiny"' in capsys.readouterr().out
    data, report = tmp_path / "tiny.csv", tmp_path / "tiny.json"
    args = ["simulate", "--model", "tiny", "--hours", "24", "--seed", "1"]
    assert main([*args, "--noise", "Y1=0.01,Y2=0.01", "--out", str(data), "--no-progress"]) == 0
    assert "scenario tiny-drift" in capsys.readouterr().out  # the model's own scenario
    # tiny-drift's words are stated at the strict tolerances
    assert main(["diagnose", str(data), "--json", str(report), "--tolerance", "strict"]) == 0
    channels = {
        f"{c['output']}/{c['input']}": c for c in json.loads(report.read_text())["channels"]
    }
    # tiny-drift: Y1/U1 gain x 1.3, Y2/U2 delay + 2 samples of 1 min
    assert channels["Y1/U1"]["gain"]["verdict"] == "higher"
    assert channels["Y2/U2"]["delay"]["verdict"] == "longer"
    assert channels["Y1/U1"]["mismatch"] == channels["Y2/U2"]["mismatch"] == "yes"
