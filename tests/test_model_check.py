"""A new user's model file: ``mpmkit model check`` on its MPC tuning, and
``simulate --open-loop-steps`` making the step test ``identify`` fits."""

import json
import math

import numpy as np
import pytest

from mpmkit.cli import main
from mpmkit.control import MPCTuning, check_tuning
from mpmkit.errors import SettingsError
from mpmkit.identification import identify
from mpmkit.models import (
    Element,
    ProcessModel,
    TransferMatrix,
    Variable,
    load_model,
    model_to_toml,
    wood_berry,
)
from mpmkit.simulation import load_scenario, open_loop_steps, simulate


def _column(delay: float, tau: float, ts: float = 4.0) -> ProcessModel:
    """One CV, one MV, in minutes: k e^{-θs}/(τs + 1) with k = 0.8."""
    return ProcessModel(
        "column",
        (Variable("F", "kg/h", 50.0, 0.0, 100.0),),
        (Variable("T", "degC", 80.0, 60.0, 100.0),),
        TransferMatrix([[Element.fotd(0.8, tau, delay)]]),
        "min",
        ts,
    )


def test_the_horizon_rules_against_hand_counted_samples():
    # 27-min delay, 30-min lag, 4-min samples: θ = 6.75 samples, τ = 7.5 samples
    model = _column(27.0, 30.0)
    fine = check_tuning(model, MPCTuning(horizon=20, control_horizon=5))
    # a move reaches the CV after ceil(6.75) + 1 (the hold) samples: 7 + 5 ≤ 20
    assert fine.ok
    # settling θ + 3τ + the hold: 6.75 + 22.5 + 1 = 30.25 samples: not covered
    (advice,) = [f for f in fine.findings if f.topic == "horizon"]
    assert advice.level == "advice" and "30.25" not in advice.text and "31 samples" in advice.text
    assert fine.suggested == {"horizon": 31, "control_horizon": 5}
    short = check_tuning(model, MPCTuning(horizon=10, control_horizon=5))
    assert not short.ok and short.findings[0].level == "warning"
    assert "N_P ≥ 13 samples" in short.findings[0].text  # 7 + 1 + 5
    covered = check_tuning(model, MPCTuning(horizon=31, control_horizon=5))
    assert not [f for f in covered.findings if f.topic == "horizon"]


def test_a_coarse_sample_and_a_zero_delay_are_said():
    model = _column(0.0, 1.5, ts=1.0)  # τ is 1.5 samples: the sample is 0.67 τ
    found = {f.topic: f for f in check_tuning(model, MPCTuning(horizon=20)).findings}
    assert "0.15–0.5 min" in found["sample time"].text  # τ/10 to τ/3 of 1.5 min
    assert "T/F" in found["no delay"].text and "'longer' or 'none'" in found["no delay"].text


def test_the_suggested_horizon_controls_the_plant(tmp_path):
    # Wood-Berry: XD/S settles slowest, θ 3 + 3 τ 63 + the hold 1 = 67 samples of 1 min
    check = check_tuning(wood_berry(), MPCTuning(horizon=40, control_horizon=5, r=(1.0, 1.0)))
    assert check.ok and check.suggested["horizon"] == 67
    tuning = MPCTuning(horizon=67, control_horizon=5, r=(1.0, 1.0))
    rec = simulate(wood_berry(), "none", "step", duration=300.0, tuning=tuning)
    # the step CV reaches its new set-point: the last hour within 2 % of the step
    step = rec.r[-1] - rec.r[0]
    k = int(np.argmax(np.abs(step)))
    err = np.abs(rec.y[-60:, k] - rec.r[-60:, k])
    assert np.all(err < 0.02 * abs(step[k])), err.max()


def test_model_check_on_the_command_line(tmp_path, capsys):
    assert main(["model", "check", "wood-berry"]) == 0
    out = capsys.readouterr().out
    assert "suggested [mpc]: horizon = 67, control_horizon = 5 (now 40 and 5)" in out
    spec = load_model("wood-berry")
    path = tmp_path / "short.toml"
    path.write_text(model_to_toml(spec.model, {"horizon": 6, "control_horizon": 2}),
                    encoding="utf-8")  # fmt: skip
    doc = tmp_path / "check.json"
    assert main(["model", "check", str(path), "--json", str(doc)]) == 1  # a warning
    out = capsys.readouterr().out
    assert "warning: horizon: N_P = 6 samples does not reach past XB/R's delay" in out
    d = json.loads(doc.read_text(encoding="utf-8"))
    assert d["ok"] is False and d["suggested"]["horizon"] == 67
    assert [c["delay_samples"] for c in d["channels"]] == [1.0, 3.0, 7.0, 3.0]


def test_open_loop_steps_are_the_closed_form_step_response():
    model = _column(6.0, 10.0, ts=1.0)  # θ 6, τ 10 samples
    rec = open_loop_steps(model, step_size=0.05)
    (s,) = rec.meta["steps"]
    start, hold, size = s["start_sample"], s["hold_samples"], s["size"]
    assert hold == math.ceil(6 + 1 + 4 * 10) and size == pytest.approx(5.0)  # 5 % of 100
    assert s["limited_by"] is None  # 0.8 × 5 = 4 degC of 20 degC room
    e = Element.fotd(0.8, 10.0, 6.0)
    t = rec.time - rec.time[start]
    # y_n is measured before u_n acts: the response at sample n is S((n - start) ts)
    truth = 80.0 + size * (e.step(t) - e.step(t - hold))
    np.testing.assert_allclose(rec.y[:, 0], truth, rtol=0, atol=1e-10)  # ZOH is exact
    assert np.all(rec.u[start : start + hold, 0] == 55.0) and rec.u[0, 0] == 50.0


def test_a_step_keeps_the_cv_within_half_its_room_and_the_mv_within_its_limits():
    narrow = ProcessModel(
        "narrow",
        (Variable("F", "kg/h", 97.0, 0.0, 100.0),),  # 5 % up would pass 100
        (Variable("T", "degC", 80.0, 78.0, 100.0),),  # 2 degC of room downwards
        TransferMatrix([[Element.fotd(0.8, 10.0, 2.0)]]),
        "min",
        1.0,
    )
    rec = open_loop_steps(narrow, step_size=0.05)
    (s,) = rec.meta["steps"]
    assert s["size"] < 0 and s["limited_by"] == "T"  # down, and smaller
    assert np.min(rec.y[:, 0]) >= 80.0 - 0.5 * 2.0 - 1e-9
    assert np.all(rec.u <= 100.0) and np.all(rec.u >= 0.0)
    with pytest.raises(SettingsError, match="share of the MV range"):
        open_loop_steps(narrow, step_size=0.0)


def test_identify_recovers_the_plant_from_its_step_test():
    # the Wood-Berry drift (XD/R gain × 1.3, XB/R delay + 2 min, XB/S τ × 1.4), noise-free
    model = wood_berry()
    plant = load_scenario("wood-berry-drift").plant(model)
    idn = identify(open_loop_steps(model, "wood-berry-drift"))
    for c in idn.channels:
        i, j = model.output_index(c.output), model.input_index(c.input)
        want, got = plant.G[i, j], c.element
        assert got.static_gain == pytest.approx(want.static_gain, rel=1e-4)
        assert got.time_constant == pytest.approx(want.time_constant, rel=1e-4)
        assert got.theta == pytest.approx(want.theta, abs=1e-3)


def test_simulate_open_loop_steps_then_identify_on_the_command_line(tmp_path, capsys):
    data, out = tmp_path / "steps.csv", tmp_path / "identified.toml"
    args = ["simulate", "--model", "wood-berry", "--scenario", "none", "--open-loop-steps"]
    args += ["--out", str(data)]
    assert main([*args, "--noise", "XD=0.01,XB=0.01", "--seed", "3"]) == 0
    text = capsys.readouterr().out
    assert "R: step +" in text and "held 69 samples (1.15 h) and back" in text
    assert main(["identify", str(data), "--model", "wood-berry", "--out", str(out)]) == 0
    fitted = load_model(str(out)).model
    for i, j, e in wood_berry().G:  # the matched plant: within 2 % (noise σ 0.01 mol %)
        assert fitted.G[i, j].static_gain == pytest.approx(e.static_gain, rel=0.02)


def test_open_loop_steps_refuses_closed_loop_options(tmp_path, capsys):
    data = str(tmp_path / "s.csv")
    args = ["simulate", "--model", "wood-berry", "--open-loop-steps", "--out", data]
    assert main([*args, "--disturbance", "XD:step@10=0.1"]) == 2
    assert "--disturbance: for the closed loop" in capsys.readouterr().err
    assert main(["simulate", "--model", "wood-berry", "--step-size", "0.1", "--out", data]) == 2
    assert "--step-size is for --open-loop-steps" in capsys.readouterr().err
    assert main([*args, "--step-size", "2"]) == 2
    assert "--step-size" in capsys.readouterr().err
