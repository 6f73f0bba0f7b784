"""The Wood–Berry column: model, built-in scenario, tuning, closed loop and CLI."""

import numpy as np
import pytest

import mpmkit
from mpmkit.cli import main
from mpmkit.errors import ScenarioError
from mpmkit.models import load_model, model_to_toml, wood_berry
from mpmkit.simulation import ChannelMismatch, Scenario, load_scenario

WB = {  # (output, input): (gain, time constant, delay), minutes (Wood & Berry 1973)
    ("XD", "R"): (12.8, 16.7, 1.0),
    ("XD", "S"): (-18.9, 21.0, 3.0),
    ("XB", "R"): (6.6, 10.9, 7.0),
    ("XB", "S"): (-19.4, 14.4, 3.0),
}


@pytest.fixture(scope="module")
def model():
    return wood_berry()


def element(model, G, out, inp):
    return G[model.output_index(out), model.input_index(inp)]


def test_model_is_the_published_column(model):
    assert model.output_names == ["XD", "XB"] and model.input_names == ["R", "S"]
    assert (model.time_unit, model.sample_time) == ("min", 1.0)
    for (out, inp), (gain, tau, delay) in WB.items():
        e = element(model, model.G, out, inp)
        # the published numbers through k/α and back: round-off
        assert (e.static_gain, e.time_constant, e.theta) == pytest.approx(
            (gain, tau, delay), rel=1e-12
        )
    delays = [e.discretize(model.sample_time).d for _, _, e in model.G]
    assert delays == [1, 3, 7, 3]
    assert model.y_op.tolist() == [96.0, 0.5] and model.u_op.tolist() == [1.95, 1.71]


def test_builtin_name_carries_tuning_and_round_trips_as_a_file(tmp_path, model):
    spec = load_model("wood-berry")
    assert spec.model == model
    assert spec.mpc == {"horizon": 40, "control_horizon": 5, "r": [1.0, 1.0]}
    f = tmp_path / "wb.toml"
    f.write_text(model_to_toml(spec.model, spec.mpc))
    back = load_model(f)
    assert back.mpc == spec.mpc
    assert back.model.experiment.dither == model.experiment.dither
    assert back.model.experiment.scenario == "wood-berry-drift"
    for (_, _, a), (_, _, b) in zip(back.model.G, model.G, strict=True):
        # written with 15 significant digits and read back: round-off
        assert (a.k, a.alpha, a.theta) == pytest.approx((b.k, b.alpha, b.theta), rel=1e-12)


def test_drift_scenario_changes_three_channels(model):
    sc = load_scenario("wood-berry-drift")
    plant = sc.plant(model).G
    xd_r = element(model, plant, "XD", "R")
    # the scenario's factors times the published numbers: round-off (approx's 1e-6 default)
    assert xd_r.static_gain == pytest.approx(1.3 * 12.8)
    assert (xd_r.time_constant, xd_r.theta) == pytest.approx((16.7, 1.0))
    xb_r = element(model, plant, "XB", "R")
    assert (xb_r.static_gain, xb_r.time_constant, xb_r.theta) == pytest.approx((6.6, 10.9, 9.0))
    xb_s = element(model, plant, "XB", "S")
    assert (xb_s.static_gain, xb_s.time_constant, xb_s.theta) == pytest.approx(
        (-19.4, 1.4 * 14.4, 3.0)
    )
    assert element(model, plant, "XD", "S") == element(model, model.G, "XD", "S")
    truth = sc.visible_truth(model)
    assert truth[("XD", "R")] == {
        "mismatch": "yes",
        "gain": "higher",
        "dynamics": "none",
        "delay": "none",
    }
    assert truth[("XB", "R")]["delay"] == "longer" and truth[("XB", "R")]["gain"] == "none"
    assert truth[("XB", "S")]["dynamics"] == "slower" and truth[("XB", "S")]["gain"] == "none"
    assert truth[("XD", "S")]["mismatch"] == "no"
    assert Scenario.from_dict(sc.to_dict()) == sc


def test_time_constant_key_keeps_the_static_gain(tmp_path, model, mill):
    c = ChannelMismatch("XB", "S", time_constant=1.4)
    assert c.to_dict()["time_constant"] == 1.4
    assert "time_constant" not in ChannelMismatch("XB", "S", gain=2.0).to_dict()
    f = tmp_path / "s.toml"
    f.write_text('[[channel]]\noutput = "XB"\ninput = "S"\ntime_constant = 0.5\n')
    e = element(model, load_scenario(f).plant(model).G, "XB", "S")
    assert (e.static_gain, e.time_constant) == pytest.approx((-19.4, 7.2))  # round-off
    assert load_scenario(f).to_toml().count("time_constant = 0.5") == 1
    with pytest.raises(ScenarioError, match="time_constant"):
        ChannelMismatch("XB", "S", time_constant=0.0)
    integrator = mpmkit.ProcessModel(
        "int",
        (mpmkit.Variable("U", "", 0, -1, 1),),
        (mpmkit.Variable("Y", "", 0, -1, 1),),
        mpmkit.TransferMatrix([[mpmkit.Element.integrator(1.0)]]),
        "min",
        1.0,
    )
    with pytest.raises(ScenarioError, match="integrator"):
        Scenario("x", (ChannelMismatch("Y", "U", time_constant=2.0),)).plant(integrator)


@pytest.mark.parametrize("scenario", ["none", "wood-berry-drift"])
def test_xd_step_settles_without_sustained_oscillation(model, scenario):
    rec = mpmkit.simulate(model, scenario, mpmkit.Excitation.step(at=10.0), duration="5h")
    assert rec.tuning.horizon == 40  # the model's tuning is the default
    xd, xb = rec.y[:, 0], rec.y[:, 1]
    err = xd - 97.0
    outside = np.flatnonzero(np.abs(err) > 0.05)  # 5 % of the 1 mol % step
    assert rec.time[outside[-1] + 1] - 10.0 <= 20.0
    # physical margins of the step response (noise-free run)
    assert err.max() < 0.1  # overshoot below 10 %
    assert np.abs(xb - 0.5).max() < 0.25  # interaction
    late = rec.time > 120.0
    assert np.abs(err[late]).max() < 1e-3 and np.abs(xb[late] - 0.5).max() < 1e-3  # 0.1 %
    # well damped: once inside the band the error crosses zero at most a few times
    after = err[outside[-1] + 1 :]
    crossings = np.count_nonzero(np.diff(np.sign(after[np.abs(after) > 1e-3])))
    assert crossings <= 3


def test_dither_with_noise_stays_inside_the_limits(model):
    rec = mpmkit.simulate(
        model, duration="1d", seed=2, noise={"XD": 0.03, "XB": 0.015}, excitation="dither"
    )
    assert rec.meta["scenario"]["name"] == "wood-berry-drift"
    assert rec.meta["excitation"]["sigma"] == {"XD": 0.1, "XB": 0.05}
    assert rec.meta["soft_limit_steps"] == 0
    for j, v in enumerate(model.inputs):
        margin = 0.2 * v.range
        assert v.low + margin < rec.u[:, j].min() and rec.u[:, j].max() < v.high - margin
    assert np.all(rec.u.std(axis=0) > 0.01)  # the dither moves both MVs


def test_cli_simulate_and_model_show(tmp_path, capsys):
    out = tmp_path / "wb.parquet"
    assert main(["simulate", "--model", "wood-berry", "--duration", "2h", "--out", str(out)]) == 0
    assert "scenario wood-berry-drift" in capsys.readouterr().out
    rec = mpmkit.read_record(out)
    assert rec.model.name == "wood-berry" and rec.n_samples == 120
    assert main(["model", "show", "wood-berry"]) == 0
    text = capsys.readouterr().out
    assert 'name = "wood-berry"' in text and "horizon = 40" in text
    bad = ["simulate", "--scenario", "paper", "--model", "wood-berry", "--out", str(out)]
    assert main([*bad, "--force"])
    assert "'PSE' is not in model wood-berry" in capsys.readouterr().err
