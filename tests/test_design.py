"""Excitation signals, recipes and schedules; the predicted bound; the design search."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.signal import welch

import mpmkit
from mpmkit.cli import main
from mpmkit.design import ClosedLoopInformation, design_excitation, paper_dither, predict
from mpmkit.detection import cramer_rao_bound, parameter_gradients
from mpmkit.errors import ScenarioError
from mpmkit.simulation import (
    ExcitationRecipe,
    SetpointSignal,
    load_excitation,
    load_scenario,
    parse_frequency,
)

NOISE = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}


@pytest.fixture(scope="module")
def mill():
    return mpmkit.mill()


def test_frequency_units():
    # unit conversions: one multiplication, round-off (pytest.approx's default 1e-6 holds it)
    assert parse_frequency("0.5rad/h", "h") == pytest.approx(0.5)
    # 1 rad/min is 60 rad/h; 60 rad/h is 1 rad/min
    assert parse_frequency("1rad/min", "h") == pytest.approx(60.0)
    assert parse_frequency("60rad/h", "min") == pytest.approx(1.0)
    assert parse_frequency(2.0, "min") == 2.0
    with pytest.raises(ScenarioError, match="not a frequency"):
        parse_frequency("fast", "h")


@pytest.mark.parametrize("family", ["multisine", "filtered"])
def test_excluded_band_is_30_db_below_the_band(mill, family):
    # a known process oscillation at 20-40 rad/h is left out of a 2-400 rad/h band
    s = SetpointSignal(family, 0.1, band=("2rad/h", "400rad/h"), exclude=(("20rad/h", "40rad/h"),))
    n = 2**15
    x = s.realise(mill, n, np.random.default_rng(3))
    # scaled to its amplitude exactly: round-off of a std over 2**15 samples, ~1e-14
    assert x.std() == pytest.approx(0.1, rel=1e-9)
    fs = 1 / mill.sample_time  # per hour
    f, p = welch(x, fs=fs, nperseg=4096)
    w = 2 * np.pi * f
    inside = p[(w > 50) & (w < 350)].mean()
    excluded = p[(w > 24) & (w < 36)].max()
    assert 10 * np.log10(inside / excluded) >= 30
    # over the whole record (its own DFT grid) nothing lies outside the band or inside the
    # excluded one: the realised spectrum there is zero to rounding
    X = np.abs(np.fft.rfft(x)) ** 2
    wk = 2 * np.pi * np.arange(X.size) / (n * mill.sample_time)
    ref = X[(wk > 50) & (wk < 350)].mean()
    # (zero to the FFT's round-off: power ~eps² n of the band's, far below 1e-12)
    assert X[(wk < 1.9) | ((wk > 20.1) & (wk < 39.9)) | (wk > 401)].max() < 1e-12 * ref


def test_prbs_hold_and_switching_probability(mill):
    x = SetpointSignal("prbs", 2.0, hold="5min").realise(mill, 3000, np.random.default_rng(1))
    assert set(np.unique(x)) == {-2.0, 2.0}
    blocks = x.reshape(-1, 30)  # 5 min = 30 samples of 10 s
    assert np.all(blocks == blocks[:, :1])
    y = SetpointSignal("prbs", 1.0, switch_probability=0.1).realise(
        mill, 200_000, np.random.default_rng(2)
    )
    # binomial share over 2e5 draws: SD 0.0007; 0.005 is 7 SDs
    assert np.mean(y[1:] != y[:-1]) == pytest.approx(0.1, abs=0.005)


def test_signal_settings_that_do_not_fit_are_refused():
    with pytest.raises(ScenarioError, match="cannot leave out"):
        SetpointSignal("white", 1.0, exclude=((1, 2),))
    with pytest.raises(ScenarioError, match="belong to family 'prbs'"):
        SetpointSignal("multisine", 1.0, hold=3)
    with pytest.raises(ScenarioError, match="amplitude"):
        SetpointSignal("white", -1.0)
    with pytest.raises(ScenarioError, match="not one of"):
        SetpointSignal("chirp", 1.0)


def test_recipe_round_trip_and_components_add(mill, tmp_path):
    r = ExcitationRecipe(
        {
            "JT": (SetpointSignal("white", 0.001), SetpointSignal("prbs", 0.0005, hold=60)),
            "SLEV": SetpointSignal("multisine", 0.1, band=("1rad/h", "100rad/h")),
        },
        name="two parts",
    )
    path = tmp_path / "r.toml"
    path.write_text(r.to_toml(), encoding="utf-8")
    back = load_excitation(path)
    assert back == r
    off = r.offsets(mill, 36_000, np.random.default_rng(0))
    assert off[:, 0].std() == 0  # PSE held
    # independent components add in variance
    # (a sample SD of two independent random parts: a few %, 3 %; the multisine alone is
    # scaled to its amplitude exactly, round-off of a std over 36,000 samples)
    assert off[:, 1].std() == pytest.approx(math.hypot(0.001, 0.0005), rel=0.03)
    assert off[:, 2].std() == pytest.approx(0.1, rel=1e-9)


def test_recipe_file_errors_name_file_and_line(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[[signal]]\ncv = "JT"\nfamily = "white"\namplitude = 1\nspeed = 3\n')
    with pytest.raises(ScenarioError, match=r"bad.toml:5: unknown key 'speed'"):
        load_excitation(p)
    p.write_text('[[signal]]\ncv = "JT"\nfamily = "white"\namplitude = 1\nhold = 3\n')
    with pytest.raises(ScenarioError, match=r"bad.toml:3: signal 1 \(JT\).*belong"):
        load_excitation(p)


def test_schedule_reproduces_the_recipe_run(mill, tmp_path):
    r = ExcitationRecipe({"JT": SetpointSignal("prbs", 0.001, hold=30)})
    run = mpmkit.simulate(mill, "paper", r, hours=1, seed=4)
    path = tmp_path / "offsets.csv"
    r.schedule(mill, len(run.time), seed=4).write_csv(path)
    sched = load_excitation(path)
    again = mpmkit.simulate(mill, "paper", str(path), seed=4)  # its length is the default
    assert len(again.time) == len(run.time)
    # the schedule's CSV keeps each offset to round-off (1e-12 on set-points of O(1)); the
    # closed loop of the same process on those set-points: the QPs' round-off, 1e-9
    np.testing.assert_allclose(again.r, run.r, atol=1e-12)
    np.testing.assert_allclose(again.y, run.y, atol=1e-9)
    with pytest.raises(ScenarioError, match="has 360 samples; the run needs 720"):
        mpmkit.simulate(mill, "paper", sched, hours=2)


def test_predicted_bound_matches_the_bound_of_a_simulated_record(mill):
    # superposition of per-CV closed-loop responses vs the bound on one run of them all
    dither = paper_dither(mill)
    pred = predict(mill, dither, 24, NOISE, scenario="paper", seed=3)
    rec = mpmkit.simulate(mill, "paper", dither, hours=24, seed=11, noise=NOISE)
    plant = load_scenario("paper").plant(mill)
    direct = {(b.output, b.input): b for b in cramer_rao_bound(rec, plant, NOISE)}
    # prediction (superposed per-CV responses, seed 3) vs one simulated record (seed 11):
    # the bounds of two noise realisations of a day agree to some 10 %; 20 % with margin
    for b in pred.bounds:
        d = direct[(b.output, b.input)]
        assert b.gain_sd == pytest.approx(d.gain_sd, rel=0.2)
        assert b.delay_sd == pytest.approx(d.delay_sd, rel=0.2)
        if not b.integrating:
            assert b.dynamics_sd == pytest.approx(d.dynamics_sd, rel=0.2)
    # information grows with the length: 4× the hours halves the half-widths
    h1, h4 = pred.half_widths(), pred.half_widths(96)
    key = ("SLEV", "CFF", "gain")
    assert h4[key] == pytest.approx(h1[key] / 2, rel=1e-12)  # a sqrt scaling: round-off


def test_parameter_gradients_give_the_bounds_standard_deviations(mill):
    # σ² cᵀM⁻¹c with the gradients the convex design uses must be the variance that
    # `bound_from_information` gets by its own delta method for every verdict parameter
    # (paper scenario: integrating and self-regulating channels, ratios away from 1)
    cli = ClosedLoopInformation(mill, "paper", noise=NOISE, duration=12.0)
    info = cli.information([(b, 1.0) for b in cli.bases(paper_dither(mill))])
    bounds = {(b.output, b.input): b for b in cli.bounds(info)}
    grads = parameter_gradients(mill, cli.plant, cli.duration)
    assert sum(len(r) for r in grads.values()) == 27
    for i, rows in grads.items():
        cov = NOISE[mill.outputs[i].name] ** 2 * np.linalg.inv(info[i])
        for o, u, part, c in rows:
            b = bounds[(o, u)]
            sd = {"gain": b.gain_sd, "dynamics": b.dynamics_sd, "delay": b.delay_sd}[part]
            # two delta methods on one information matrix, inverted: its condition number
            # (up to 1.5e9 here) times eps, ~2e-7 relative; 1e-5 with margin
            assert math.sqrt(c @ cov @ c) == pytest.approx(sd, rel=1e-5), (o, u, part)


def test_a_plant_hypothesis_that_makes_a_channel_integrating_is_refused(mill):
    from mpmkit.simulation import ChannelMismatch, Scenario

    pole0 = Scenario("pole0", (ChannelMismatch("PSE", "CFF", pole=0.0),))
    with pytest.raises(mpmkit.SettingsError, match="PSE/CFF integrating"):
        predict(mill, paper_dither(mill), 6, NOISE, scenario=pole0)


def test_prediction_needs_noise(mill):
    with pytest.raises(mpmkit.SettingsError, match="noise"):
        predict(mill, paper_dither(mill), 24, {})


@pytest.mark.slow  # a 40-s study; the shipped design's budgets are checked in the default run
def test_design_stays_within_its_budgets_and_decides_no_less(mill):
    cli = ClosedLoopInformation(mill, "none", noise=NOISE, duration=12.0)
    d = design_excitation(cli, 12.0)
    ratio = d.prediction.cost.ratio(d.paper.cost)
    # the budgets hold on the expectation; a realisation may differ by a few percent
    assert max(ratio["cv_std"].values()) <= 1.05
    assert max(ratio["move_std"].values()) <= 1.05
    assert max(ratio["travel"].values()) <= 1.05
    assert d.prediction.decidable >= d.paper.decidable
    # the recipe runs in the simulator as it is written
    rec = mpmkit.simulate(mill, "paper", d.recipe, hours=1, seed=0)
    assert rec.meta["excitation"]["kind"] == "recipe"


def test_a_tight_budget_still_gives_an_excitation_that_loads_back(tmp_path):
    # at a fifth of the CV budget Clarabel stops short on the last steps (numerical error,
    # insufficient progress): the design must still be a real excitation within the budget,
    # never an empty recipe that `load_excitation` refuses
    from mpmkit.models import load_model

    wb = load_model("wood-berry").model
    noise = {"XD": 0.03, "XB": 0.015}
    duration = mpmkit.models.convert_time(48.0, "h", wb.time_unit)
    cli = ClosedLoopInformation(wb, "wood-berry-drift", noise=noise, duration=duration)
    d = design_excitation(cli, 48.0, cv_budget=0.2)
    assert d.recipe.signals and d.prediction.decidable >= 6  # the noise alone decides 5
    ratio = d.prediction.cost.ratio(d.paper.cost)
    assert max(ratio["cv_std"].values()) <= 0.2 * 1.05
    path = tmp_path / "tight.toml"
    path.write_text(d.recipe.to_toml(), encoding="utf-8")
    assert load_excitation(str(path)).signals.keys() == d.recipe.signals.keys()


def test_cli_design_predicts_a_given_excitation(tmp_path, capsys):
    r = tmp_path / "prbs.toml"
    r.write_text(
        ExcitationRecipe({"JT": SetpointSignal("prbs", 0.001, hold="5min")}).to_toml(),
        encoding="utf-8",
    )
    js = tmp_path / "p.json"
    code = main(
        ["design", "--noise", "PSE=0.0005,JT=0.0005,SLEV=0.05", "--hours", "6h",
         "--excitation", str(r), "--json", str(js)]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    assert "paper ±95%" in out and "Hours until 90 %" in out
    assert "JT/MFO" in out
    # an integrating channel's pole half-width (near 0 per hour) in significant figures
    pole = next(line for line in out.splitlines() if line.startswith("JT/MFO     pole α_p"))
    assert "±0.000" not in pole and re.search(r"±\d\.?\d*(e-\d+)?/h", pole), pole
    assert js.exists()
    code = main(["design", "--noise", "PSE=0.0005", "--excitation", str(r), "--json", str(r)])
    assert code == 2
    assert "overwrite" in capsys.readouterr().err


def test_cli_simulate_takes_an_excitation_file(tmp_path, capsys):
    r = tmp_path / "x.toml"
    r.write_text(ExcitationRecipe({"SLEV": SetpointSignal("white", 0.1)}).to_toml())
    out = tmp_path / "run.csv"
    assert main(["simulate", "--excitation", str(r), "--hours", "0.5", "--out", str(out)]) == 0
    assert main(["simulate", "--excitation", "wobble", "--out", str(out), "--force"]) == 2
    assert "excitation file" in capsys.readouterr().err


def test_shipped_mill_design_is_within_the_default_budgets(mill):
    from mpmkit.design import mill_design

    cli = ClosedLoopInformation(mill, "paper", noise=NOISE, duration=24.0, seed=1)
    d, p = cli.predict(mill_design()), cli.predict(paper_dither(mill))
    ratio = d.cost.ratio(p.cost)
    for key in ("cv_std", "move_std", "travel"):
        assert max(ratio[key].values()) <= 1.05, (key, ratio[key])
    assert d.decidable >= p.decidable - 1  # realisations differ by a borderline verdict
