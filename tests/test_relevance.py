"""Control relevance: the linear loop's cost and stability against the MPC's own closed loop
in the time domain, the profile's spectra against their closed forms, the bands' words."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mpmkit.control import MPC, MPCTuning
from mpmkit.models import Element, mill, wood_berry
from mpmkit.relevance import (
    Disturbance,
    LinearController,
    OperatingProfile,
    control_impact,
    control_tolerances,
    relevance_verdict,
)
from mpmkit.relevance._channels import changed, replace_element
from mpmkit.verdicts import ChannelBands, Tolerances, delay_verdict, gain_verdict

WB_TUNING = MPCTuning(horizon=40)


@pytest.fixture(scope="module")
def wb():
    model = wood_berry()
    mpc = MPC(model, WB_TUNING)
    return model, mpc, LinearController.of(mpc)


def _step_cost_simulated(mpc, G, step, n=3000):
    """Σ eᵀQe + ΔuᵀRΔu of a set-point step from rest, run by the constrained MPC (daqp)."""
    loop = mpc.closed_loop(G.realize(mpc.model.sample_time))
    r = np.tile(step, (n, 1))
    res = loop.run(r, np.zeros_like(r))
    assert res.soft_steps == 0  # no constraint active: the MPC is the linear controller
    q, rw = mpc.tuning.weights(mpc.model)
    e = r - res.y
    tail = np.abs(e[-100:]).max() + np.abs(res.du[-100:]).max()
    assert tail < 1e-9 * (1 + np.abs(step).max())  # the transient has died out
    return float(np.sum(e**2 @ q) + np.sum(res.du**2 @ rw))


@pytest.mark.parametrize("mismatch", [None, ("gain", 1, 1, 1.15), ("delay", 0, 1, 2.0)])
def test_step_cost_by_parseval_equals_the_mpc_run_in_time(wb, mismatch):
    """A set-point step's summed cost from the frequency responses (Parseval, with the step
    as the shaping 1/(1 − z⁻¹)) equals the sum over the MPC's own time-domain run, for the
    model as plant and for two mismatched plants. Tolerance 2e-3 relative: the trapezoid
    rule on the 1024-point grid (4096 points agree to 1e-4)."""
    model, mpc, lc = wb
    G = model.G
    if mismatch is not None:
        part, i, j, value = mismatch
        G = replace_element(G, i, j, changed(G[i, j], part, value, False, model.sample_time))
    step = np.array([0.3, -0.2])
    Fr = step[None, :] / (1.0 - np.exp(-1j * lc.w))[:, None]
    # Parseval over (−π, π] of a real sequence: (1/π)∫₀^π |E|² dω; `cost` integrates so.
    # Its inputs are independent: the sum of one step per CV, each run on its own.
    J_freq = float(lc.cost(lc.plant_response(G), Fr))
    J_time = sum(_step_cost_simulated(mpc, G, step * np.eye(2)[k]) for k in range(2))
    assert J_freq == pytest.approx(J_time, rel=2e-3)
    if mismatch is not None:  # the impact's rank-one path: one channel changed
        _, i, j, _ = mismatch
        one = lc.channel_cost(lc.plant_response(model.G), i, j, Fr)
        J_rank_one = float(one(lc.channel_response(G[i, j])))
        assert J_rank_one == pytest.approx(J_time, rel=2e-3)  # the same quadrature
        assert J_rank_one == pytest.approx(J_freq, rel=1e-9)  # the same algebra: round-off


def test_rank_one_cost_is_the_loop_inverse_on_the_mill_with_its_integrator():
    """The impact's rank-one update (Sherman–Morrison) against the loop inverse on the
    mill, 20 random changes of every channel, with set-points and disturbances. 1e-5
    relative: at the lowest frequencies (1e-6 rad/sample) SLEV's integrator puts the loop
    matrix's condition near 1e9, where the two paths round differently (3e-7 seen)."""
    model = mill()
    lc = LinearController.of(MPC(model, MPCTuning()), np.geomspace(1e-6, math.pi, 512))
    prof = OperatingProfile().resolve(model, 20)
    Fr, _ = prof.shaping(model, lc.w)
    Fv = 0.3 * Fr
    P0 = lc.plant_response(model.G)
    rng = np.random.default_rng(7)
    for i, j, e in model.G:
        if e is None:
            continue
        els = []
        for _ in range(20):
            pole = e.alpha * rng.uniform(0.5, 2.0) if e.alpha > 0 else None  # integrator kept
            shift = rng.uniform(0, 3) * model.sample_time
            els.append(e.mismatched(rng.uniform(0.5, 2.0), pole, shift))
        P = np.repeat(P0[None], len(els), axis=0)
        for n, el in enumerate(els):
            P[n, :, i, j] = lc.channel_response(el)
        fast = lc.channel_cost(P0, i, j, Fr, Fv)(P[:, :, i, j])
        np.testing.assert_allclose(fast, lc.cost(P, Fr, Fv), rtol=1e-5)


def test_stability_agrees_with_the_growth_of_the_time_domain_run(wb):
    """The eigenvalue test says unstable exactly where the MPC's own run grows: XB/S with a
    delay shorter by 2 samples than the model's (the loop over-reacts) against the model."""
    model, mpc, lc = wb
    bad = replace_element(model.G, 1, 1, changed(model.G[1, 1], "delay", -2.0, False, 1.0))
    n = 4000
    r = np.tile([1e-4, 0.0], (n, 1))  # tiny: no limit is reached while the run grows
    for G, stable in ((model.G, True), (bad, False)):
        assert lc.stable(G) is stable
        res = mpc.closed_loop(G.realize(model.sample_time)).run(r, np.zeros_like(r))
        e = np.abs(r - res.y).max(axis=1)
        if stable:  # the step's error has died out
            assert e[-500:].max() < 1e-6 * 1e-4
        else:  # grows ten thousand times past the step until the MVs' limits hold it
            assert e.max() > 1e4 * 1e-4


def test_profile_spectrum_has_the_random_steps_variance_and_correlation():
    """(1/π)∫|F|² dω is the variance σ² and (1/π)∫|F|² cos ω dω the lag-1 covariance
    a σ² of the random-step set-point (a = 1 − 1/hold): the closed forms. Tolerance 1e-3:
    the grid's trapezoid rule (the spectrum is peaked at ω < 1/hold)."""
    model = wood_berry()
    prof = OperatingProfile(setpoint_std={"XD": 0.4}, hold=50).resolve(model, 40)
    w = np.geomspace(1e-7, math.pi, 20000)
    Fr, Fv = prof.shaping(model, w)
    assert Fv is None
    s = np.abs(Fr[:, 0]) ** 2
    assert np.trapezoid(s, w) / math.pi == pytest.approx(0.16, rel=1e-3)
    assert np.trapezoid(s * np.cos(w), w) / math.pi == pytest.approx(0.16 * 0.98, rel=1e-3)
    assert prof.setpoint_std["XB"] == pytest.approx(0.05 * model.outputs[1].range)


def test_disturbance_spectrum_is_the_ar_process_variance():
    """σ²/(1 − a²) for v = σ/(1 − a z⁻¹) w: the AR(1) closed form."""
    d = Disturbance(0.3, (1.0, -0.8))
    w = np.geomspace(1e-7, math.pi, 20000)
    var = np.trapezoid(np.abs(d.shaping(w)) ** 2, w) / math.pi
    assert var == pytest.approx(0.09 / (1 - 0.64), rel=1e-3)


def test_bands_replace_the_symmetric_tolerances_channel_by_channel():
    """A channel's band decides its words; other channels keep ±5 % / ±0.3 sample."""
    band = ChannelBands((0.7, 1.6), (0.5, 1.3), (-2.0, 0.5), None)
    tol = Tolerances(bands=(("XD", "R", band),), name="control")
    mine, other = tol.for_channel("XD", "R"), tol.for_channel("XB", "S")
    assert gain_verdict(1.3, 1.25, 1.35, mine) == "none"
    assert gain_verdict(1.3, 1.25, 1.35, other) == "higher"
    assert gain_verdict(1.8, 1.7, 1.9, mine) == "higher"
    assert gain_verdict(0.6, 0.55, 0.65, mine) == "lower"
    assert delay_verdict(1.0, 0.8, 1.2, 1.0, mine) == "longer"  # beyond +0.5 sample
    assert delay_verdict(-1.0, -1.2, -0.8, 1.0, mine) == "none"  # within −2 samples
    assert delay_verdict(-1.0, -1.2, -0.8, 1.0, other) == "shorter"


def test_relevance_words():
    assert relevance_verdict(0.15, 0.4, 0.1) == "matters"
    assert relevance_verdict(-0.02, 0.08, 0.1) == "harmless"
    assert relevance_verdict(0.05, 0.2, 0.1) == "inconclusive"
    assert relevance_verdict(0.2, math.inf, 0.1) == "matters"
    assert relevance_verdict(math.nan, math.nan, 0.1) == "inconclusive"


def test_tolerance_edges_cost_the_threshold_or_border_instability(tmp_path, monkeypatch):
    """Each edge found by the search costs the threshold (to the bisection's precision: 10
    halvings of a bracket at most 3× wide leave the edge within 0.2 %) or has the loss of
    stability just beyond it; a matched model costs nothing. The table is cached on disk."""
    monkeypatch.setenv("MPMKIT_CACHE_DIR", str(tmp_path))
    model = wood_berry()
    table = control_tolerances(model, WB_TUNING)
    assert list(tmp_path.glob("tolerances-*.json"))
    again = control_tolerances(model, WB_TUNING)
    assert again.to_dict() == table.to_dict()
    lc = LinearController.of(MPC(model, WB_TUNING))
    prof = OperatingProfile().resolve(model, WB_TUNING.horizon)
    sh = prof.shaping(model, lc.w)
    P0 = lc.plant_response(model.G)
    J0 = float(lc.cost(P0, *sh))
    for c in table.channels:
        i, j = model.output_names.index(c.output), model.input_names.index(c.input)
        for part in ("gain", "dynamics", "delay"):
            for side, e in zip((-1, 1), getattr(c, part), strict=True):
                if e.kind == "limit":
                    continue
                el = changed(model.G[i, j], part, e.value, False, model.sample_time)
                P = P0.copy()
                P[:, i, j] = lc.channel_response(el)
                rise = float(lc.cost(P, *sh)) / J0 - 1
                assert lc.stable(replace_element(model.G, i, j, el))
                if e.kind == "loss":
                    assert rise == pytest.approx(0.10, abs=0.01), (c.output, c.input, part)
                else:
                    step = 1.05**side if part != "delay" else None
                    value = e.value * step if step else e.value + 0.25 * side
                    beyond = changed(model.G[i, j], part, value, False, model.sample_time)
                    assert not lc.stable(replace_element(model.G, i, j, beyond))


class _Fit:
    """A diagnosis's fit of one channel: parameters, covariance and verdicts."""

    def __init__(self, rho, alpha_p, dtheta, sd, gain_word="none"):
        from mpmkit.verdicts import Verdict

        self.rho, self.alpha_p, self.dtheta, self.integrating = rho, alpha_p, dtheta, False
        self.cov = np.diag(np.square(sd))
        v = Verdict("none", 1.0, (1.0, 1.0))
        self.gain, self.dynamics, self.delay = Verdict(gain_word, rho, (rho, rho)), v, v
        self.mismatch = "no" if gain_word == "none" else "yes"
        self.reason = ""


def _fits(model, changes, sd=(1e-4, 1e-6, 1e-4)):
    out = []
    for i in range(model.G.shape[0]):
        row = []
        for j in range(model.G.shape[1]):
            e = model.G[i, j]
            rho, alpha, dth = changes.get((i, j), (1.0, e.alpha, 0.0))
            row.append(_Fit(rho, alpha, dth, sd, "higher" if rho > 1 else "none"))
        out.append(row)
    return out


def test_impact_of_exact_fits_is_the_plants_cost_and_ranks_the_costly_channel_first(wb):
    """With exact, almost certain fits the impact is the cost of the true plant: none for
    the model itself, and for XB/R with a gain 30 % higher (beyond its band's +21 %) the
    channel `matters`, comes first in the ranking, and correcting it recovers the whole
    rise."""
    model, _, lc = wb
    prof = OperatingProfile().resolve(model, WB_TUNING.horizon)
    sh = prof.shaping(model, lc.w)
    matched = control_impact(lc, _fits(model, {}), sh, 0.1)
    assert abs(matched.cost_increase) < 1e-9
    assert {c.verdict for c in matched.channels} == {"harmless"}
    e = model.G[1, 0]
    imp = control_impact(lc, _fits(model, {(1, 0): (1.3, e.alpha, 0.0)}), sh, 0.1)
    plant = replace_element(model.G, 1, 0, Element(1.3 * e.k, e.alpha, e.theta))
    assert lc.stable(plant)
    P = lc.plant_response(plant)
    truth = float(lc.cost(P, *sh) / lc.cost(lc.plant_response(model.G), *sh)) - 1
    assert imp.cost_increase == pytest.approx(truth, rel=1e-9)
    assert imp.channel("XB", "R").verdict == "matters"
    assert imp.ranking()[0].output == "XB" and imp.ranking()[0].input == "R"
    assert imp.ranking()[0].recovery == pytest.approx(truth, rel=1e-9)


def test_mill_integrator_leak_is_a_real_loss_of_stability():
    """An integrating channel of the mill that leaks (plant pole 0.1 1/h on SLEV/CFF) makes
    the MPC's own constrained run drift away within two days, as the eigenvalues say."""
    model = mill()
    mpc = MPC(model, MPCTuning())
    lc = LinearController.of(mpc)
    e = model.G[2, 0]
    leak = replace_element(model.G, 2, 0, Element(e.k, 0.1, e.theta))
    assert lc.stable(model.G) and not lc.stable(leak)
    n = 2 * 8640
    r = np.zeros((n, 3))
    r[100:, 2] = 0.3
    res = mpc.closed_loop(leak.realize(model.sample_time)).run(r, np.zeros_like(r))
    err = np.abs(r[:, 2] - res.y[:, 2])
    assert err[8640:].max() > 3 * err[:8640].max()


def test_cli_tolerances_writes_the_table(tmp_path, monkeypatch):
    from mpmkit.cli import main

    monkeypatch.setenv("MPMKIT_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "wb.json"
    assert main(["tolerances", "--model", "wood-berry", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert [(c["output"], c["input"]) for c in doc["channels"]] == [
        ("XD", "R"), ("XD", "S"), ("XB", "R"), ("XB", "S")
    ]  # fmt: skip
    kinds = {c[p][s]["kind"] for c in doc["channels"] for p in ("gain", "delay")
             for s in ("low", "high")}  # fmt: skip
    assert kinds <= {"loss", "unstable", "limit"} and "loss" in kinds


def test_user_bands_from_the_model_file_and_the_command_line(tmp_path, capsys):
    """A model file's [[tolerance]] and --band replace the bands they name: XD/R's gain
    ×1.3 (wood-berry-drift) is `higher` at ±5 %, `none` in a band up to ×1.5 given in the
    file, `higher` again when --band narrows it back; a band of a channel the model lacks,
    or one that does not contain 1, is refused naming the file and line."""
    from mpmkit.cli import main
    from mpmkit.models import model_to_toml

    model = wood_berry()
    text = model_to_toml(model, mpc={"horizon": 40, "r": [1.0, 1.0]})
    good = tmp_path / "wb.toml"
    good.write_text(text + '\n[[tolerance]]\noutput = "XD"\ninput = "R"\ngain = [0.5, 1.5]\n')
    data = tmp_path / "d.parquet"
    args = ["simulate", "--model", "wood-berry", "--hours", "48", "--seed", "3"]
    assert main([*args, "--out", str(data), "--no-progress"]) == 0
    out = tmp_path / "d.json"

    def xd_r(*extra) -> dict:
        diag = ["diagnose", str(data), "--json", str(out), "--force", "--tolerance", "strict"]
        assert main([*diag, *extra]) == 0
        doc = json.loads(out.read_text())
        return next(c for c in doc["channels"] if (c["output"], c["input"]) == ("XD", "R"))

    assert xd_r()["gain"]["verdict"] == "higher"
    wide = xd_r("--model", str(good))
    assert wide["gain"]["verdict"] == "none" and wide["band"]["gain_ratio"] == [0.5, 1.5]
    narrow = xd_r("--model", str(good), "--band", "XD/R:gain=0.95..1.05")
    assert narrow["gain"]["verdict"] == "higher"
    capsys.readouterr()
    bad = tmp_path / "bad.toml"
    bad.write_text(text + '\n[[tolerance]]\noutput = "XD"\ninput = "R"\ngain = [1.1, 1.5]\n')
    assert main(["diagnose", str(data), "--model", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.toml:" in err and "must contain 1" in err
    assert main(["diagnose", str(data), "--band", "XD/Q:gain=0.5..2"]) == 2
    assert "no such channel" in capsys.readouterr().err


def test_a_cliffs_e_folding_time_is_the_growth_of_the_constrained_run(tmp_path, monkeypatch):
    """The ill-conditioned LV column (benchmarks/plants): its yD/L gain band ends in a
    cliff. Just beyond it, the MPC's own run from a tiny set-point step grows at the rate the
    table's e-folding time says: measured between two windows of the run before any limit
    is reached, within 10 % (the envelope of an oscillating mode read at its peaks)."""
    from pathlib import Path

    from mpmkit.cases import model_spec, model_tuning

    monkeypatch.setenv("MPMKIT_CACHE_DIR", str(tmp_path))
    spec = model_spec(str(Path(__file__).parents[1] / "benchmarks/plants/lv-column.toml"))
    model, tuning = spec.model, model_tuning(spec)
    edge = control_tolerances(model, tuning).channel("yD", "L").gain[0]
    assert edge.kind == "unstable" and 20 < edge.efold < 1e4
    el = changed(model.G[0, 0], "gain", edge.value / 1.05, False, model.sample_time)
    G = replace_element(model.G, 0, 0, el)
    n = int(8 * edge.efold)
    r = np.tile([1e-9, 0.0], (n, 1))  # far from every limit for the whole run
    res = MPC(model, tuning).closed_loop(G.realize(model.sample_time)).run(r, np.zeros_like(r))
    e = np.abs(r - res.y).max(axis=1)
    a, b = int(3 * edge.efold), int(7 * edge.efold)
    span = int(edge.efold)
    rate = math.log(e[b : b + span].max() / e[a : a + span].max()) / (b - a)
    assert rate * edge.efold == pytest.approx(1.0, rel=0.1)


def test_write_model_names_what_matters_first(tmp_path, capsys):
    """wood-berry-drift, noise-free: XB/R's longer delay and XB/S's slower dynamics are both
    beyond their bands; --write-model re-identifies both and names XB/R first, with what
    correcting it recovers (the ranking's first entry)."""
    from mpmkit.cli import main

    data, fixed = tmp_path / "d.parquet", tmp_path / "fixed.toml"
    args = ["simulate", "--model", "wood-berry", "--hours", "48", "--seed", "3"]
    assert main([*args, "--out", str(data), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["diagnose", str(data), "--write-model", str(fixed), "--json", "-"]) == 0
    out = capsys.readouterr()
    doc = json.loads(out.out)
    first = doc["control"]["ranking"][0]
    line = next(s for s in out.err.splitlines() if s.startswith("wrote"))
    assert (first["output"], first["input"]) == ("XB", "R")
    named = line.split("re-identified (", 1)[1]
    assert named.startswith(f"XB/R recovers {100 * first['recovery']:.1f} %")


def test_a_correction_that_restores_stability_ranks_first_and_says_so():
    """A channel whose mismatch alone makes the loop unstable recovers an unbounded cost:
    it ranks before any finite recovery (it had been left out of the ranking), the JSON
    and the answer say so; no recovery (NaN) is not ranked."""
    from mpmkit.models import wood_berry
    from mpmkit.relevance import ChannelImpact, ControlAnswer, Impact, ToleranceTable

    cliff = ChannelImpact("XB", "S", "matters", math.inf, (math.inf, math.inf), math.inf)
    big = ChannelImpact("XD", "R", "matters", 0.8, (0.6, 1.0), 0.9)
    lost = ChannelImpact("XB", "R", "inconclusive", math.inf, (0.1, math.inf), math.nan)
    imp = Impact(0.1, math.inf, (math.inf, math.inf), (big, cliff, lost), 1.0, 100, 1, "matters")
    assert [(c.output, c.input) for c in imp.ranking()] == [("XB", "S"), ("XD", "R")]
    first = imp.to_dict()["ranking"][0]
    assert first["recovery"] is None and first["restores_stability"] is True
    prof = OperatingProfile().resolve(wood_berry(), 40)
    table = ToleranceTable("wood-berry", 0.1, 1.0, {}, ())
    text = ControlAnswer(table, imp, prof, "record").summary().as_text()
    assert "Re-identify first: XB/S (correcting it restores the loop's stability)" in text
