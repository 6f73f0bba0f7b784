"""Excitation design against Monte Carlo: predicted half-widths and verdicts vs measured ones.

Run:  .venv/bin/python benchmarks/excitation_design.py [--seeds 20] [--workers 2]

For the mill (paper scenario, realistic noise PSE=JT=0.0005, SLEV=0.05, 24 h):

1. designs an excitation at default budgets and one at ``--cv-budget 4`` (plant hypothesis
   ``none``: the design does not know the mismatch), and one at default budgets at the
   ``paper`` hypothesis (a second test designed at what a first day's diagnosis found),
   timing each;
2. predicts, at the true (paper) plant, each excitation's 95 % half-widths and decidable
   verdicts (at 95 % for both levels, as the issue counts them, and at the tool's levels);
3. simulates ``--seeds`` runs of each (paper dither, PRBS 30 min at the dither's σ, the two
   designs), diagnoses them with the time-domain estimator and compares: Monte Carlo
   half-width 1.96·std of the estimates against the predicted one, right / wrong verdicts;
4. measures each excitation's cost on noise-free runs of the same seeds (CV std, MV move
   std, travel per hour) against the paper dither's, and MV limit hits on the noisy runs;
5. null runs (scenario none) with the default design;
6. the Wood–Berry column (dead times of 1–7 samples): design vs white dither at equal
   budgets, predicted and measured.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import mpmkit
from mpmkit.design import ClosedLoopInformation, ExcitationCost, design_excitation, paper_dither
from mpmkit.detection import PMRSettings, Tolerances, estimate_pmr
from mpmkit.models import load_model
from mpmkit.simulation import Excitation, ExcitationRecipe, SetpointSignal, load_scenario

sys.path.insert(0, str(Path(__file__).parent))
from accuracy_pmr import score

PLANTS = {
    "mill": ("mill", "paper", {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}),
    "wood-berry": ("wood-berry", "wood-berry-drift", {"XD": 0.03, "XB": 0.015}),
}
PARTS = ("gain", "dynamics", "delay")


def model_of(name: str):
    return mpmkit.mill() if name == "mill" else load_model(name).model


def prbs_recipe(model, hold: int) -> ExcitationRecipe:
    sig = Excitation().sigmas(model)
    return ExcitationRecipe(
        {cv: (SetpointSignal("prbs", s, hold=hold),) for cv, s in sig.items() if s > 0},
        name=f"PRBS hold {hold}",
    )


def estimates(channels) -> dict:
    out = {}
    for c in channels:
        key = (c["output"], c["input"])
        dyn = c["dynamics"].get("plant_pole") if c["integrating"] else c["dynamics"].get("ratio")
        out[key] = {
            "gain": c["gain"].get("ratio"),
            "dynamics": dyn,
            "delay": c["delay"].get("difference"),
        }
    return out


def run(job):
    plant, scen, recipe, hours, seed = job
    model_name, _, noise = PLANTS[plant]
    model = model_of(model_name)
    rec = mpmkit.simulate(model, scen, recipe, hours=hours, seed=seed, noise=noise)
    clean = mpmkit.simulate(model, scen, recipe, hours=hours, seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = estimate_pmr(rec, PMRSettings(estimator="time"))
    truth = load_scenario(scen).visible_truth(model)
    u = rec.u
    lo = np.array([v.low for v in model.inputs])
    hi = np.array([v.high for v in model.inputs])
    rng_ = hi - lo
    at_limit = np.any((u <= lo + 1e-9 * rng_) | (u >= hi - 1e-9 * rng_), axis=1)
    du = np.diff(clean.u, axis=0, prepend=clean.u[:1])
    cost = ExcitationCost.of(model, du, clean.y - model.y_op)
    return {
        "score": score(res.channels(), truth),
        "est": estimates(res.channels()),
        "yes": sum(c["mismatch"] == "yes" for c in res.channels()),
        "n": len(res.channels()),
        "cost": cost,
        "limit_steps": int(at_limit.sum()),
        "soft": rec.meta["soft_limit_steps"],
    }


def mc_halfwidths(results, z: float, robust: bool = False) -> dict:
    """z × the spread of the estimates over the seeds: their SD, or (``robust``) 1.4826 ×
    their median absolute deviation, the SD of a normal core that one far estimate of a
    weak ratio does not inflate."""
    keys = results[0]["est"].keys()
    out = {}
    for key in keys:
        for p in PARTS:
            xs = np.array([r["est"][key][p] for r in results if r["est"][key][p] is not None])
            if xs.size <= 2:
                out[(*key, p)] = math.nan
            elif robust:
                out[(*key, p)] = z * 1.4826 * float(np.median(np.abs(xs - np.median(xs))))
            else:
                out[(*key, p)] = z * float(np.std(xs, ddof=1))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--null-seeds", type=int, default=10)
    ap.add_argument("--wb-seeds", type=int, default=10)
    ap.add_argument("--wb-hours", type=float, default=48.0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    t_all = time.perf_counter()
    hours = 24.0
    model = mpmkit.mill()
    noise = PLANTS["mill"][2]
    designs = {}
    for hyp, budget in (("none", 1.0), ("none", 4.0), ("paper", 1.0)):
        t0 = time.perf_counter()
        cli = ClosedLoopInformation(model, hyp, noise=noise, duration=hours)
        d = design_excitation(cli, hours, cv_budget=budget)
        designs[hyp, budget] = d.recipe
        print(f"design, cv budget {budget:g}: {time.perf_counter() - t0:.1f} s (hypothesis {hyp})")
    excitations = {
        "paper dither": paper_dither(model),
        "PRBS 30 min": prbs_recipe(model, 180),
        "design": designs["none", 1.0],
        "design cv×4": designs["none", 4.0],
        # the sequential test: a first day diagnosed, the second designed at what it found
        "design@paper": designs["paper", 1.0],
    }
    tol95 = Tolerances(direction_confidence=0.95)
    preds, preds95 = {}, {}
    for name, r in excitations.items():
        preds[name] = ClosedLoopInformation(model, "paper", noise=noise, duration=hours).predict(r)
        preds95[name] = ClosedLoopInformation(
            model, "paper", noise=noise, duration=hours, tolerances=tol95
        ).predict(r)
    jobs = [
        ("mill", "paper", r, hours, s) for r in excitations.values() for s in range(args.seeds)
    ]
    jobs += [
        ("mill", "none", designs["none", 1.0], hours, 500 + s) for s in range(args.null_seeds)
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        out = list(pool.map(run, jobs))
    by = {name: out[k * args.seeds : (k + 1) * args.seeds] for k, name in enumerate(excitations)}
    nulls = out[len(excitations) * args.seeds :]

    z = Tolerances().z
    print(f"\nmill, paper scenario, realistic noise, {hours:g} h, {args.seeds} seeds per row")
    head = (
        f"{'excitation':<14}{'pred@95%':>9}{'pred':>6}{'h to 90%':>10}{'right':>8}{'wrong':>7}"
        f"{'MC/pred median':>16}{'within ±25%':>13}"
    )
    print(head)
    print("-" * len(head))
    paper_cost = [r["cost"] for r in by["paper dither"]]
    for name in excitations:
        res = by[name]
        right = sum(r["score"][0] for r in res)
        wrong = sum(r["score"][1] for r in res)
        tot = sum(sum(r["score"]) for r in res)
        mc = mc_halfwidths(res, z)
        mc_r = mc_halfwidths(res, z, robust=True)
        pw = preds[name].half_widths()
        ratios, targeted, robust = [], [], []
        for b in preds[name].bounds:
            for p in PARTS:
                key = (b.output, b.input, p)
                half, gap = b.margin[p]
                if preds[name].truth[(b.output, b.input)][p] is None or not math.isfinite(pw[key]):
                    continue
                # Wald-type parameters the excitation can nearly decide (gain, τ ratio);
                # delays snap to the truth (profile on the exact-ZOH delay) and integrating
                # poles sit on their bound 0, so their spread is not a Wald half-width
                if p == "delay" or (b.integrating and p == "dynamics"):
                    continue
                if gap > 0 and half / gap < 3 and math.isfinite(mc[key]):
                    ratio = mc[key] / pw[key]
                    ratios.append(ratio)
                    targeted.append((key, ratio))
                    robust.append((key, mc_r[key] / pw[key]))
        ok = sum(0.75 <= x <= 1.25 for x in ratios)
        med = float(np.median(ratios)) if ratios else math.nan
        print(
            f"{name:<14}{preds95[name].decidable:>6}/36{preds[name].decidable:>3}/36"
            f"{preds[name].hours_to_share():>10.0f}{100 * right / tot:>7.1f}%{wrong:>7d}"
            f"{med:>16.2f}{ok:>9d}/{len(ratios):<3d}"
        )
        outside = [f"{'/'.join(k)} {x:.2f}" for k, x in targeted if not 0.75 <= x <= 1.25]
        if outside:
            print(f"    outside ±25 %: {', '.join(outside)}")
        r_ok = sum(0.75 <= x <= 1.25 for _, x in robust)
        r_out = [f"{'/'.join(k)} {x:.2f}" for k, x in robust if not 0.75 <= x <= 1.25]
        print(
            f"    robust spread (1.4826 MAD): within ±25 % {r_ok}/{len(robust)}"
            + (f"; outside: {', '.join(r_out)}" if r_out else "")
        )
        ratio = {}
        for key in ("cv_std", "move_std", "travel"):
            for v in getattr(res[0]["cost"], key):
                a = np.mean([getattr(c, key)[v] for c in paper_cost])
                b = np.mean([getattr(r["cost"], key)[v] for r in res])
                ratio[f"{key} {v}"] = b / a if a > 0 else math.inf
        worst = max(ratio.items(), key=lambda kv: kv[1])
        hits = sum(r["limit_steps"] for r in res)
        soft = sum(r["soft"] for r in res)
        print(
            "    cost vs paper dither (noise-free runs, mean over seeds): "
            + ", ".join(f"{k} {v:.2f}" for k, v in ratio.items())
            + f"; worst {worst[0]} {worst[1]:.2f}; MV-limit samples {hits}, "
            f"soft-limit steps {soft}"
        )
    yes = sum(r["yes"] for r in nulls)
    n = sum(r["n"] for r in nulls)
    print(
        f"\nnull (scenario none), default design, {args.null_seeds} seeds: channels 'yes' "
        f"{yes}/{n} = {100 * yes / max(n, 1):.1f} %"
    )
    wood_berry(args)
    print(f"\nwall time {time.perf_counter() - t_all:.0f} s")


def wood_berry(args) -> None:
    model = model_of("wood-berry")
    _, scen, noise = PLANTS["wood-berry"]
    hours = args.wb_hours
    duration = mpmkit.models.convert_time(hours, "h", model.time_unit)
    t0 = time.perf_counter()
    cli = ClosedLoopInformation(model, "none", noise=noise, duration=duration)
    d = design_excitation(cli, hours)
    t_design = time.perf_counter() - t0
    white = paper_dither(model)
    ev = ClosedLoopInformation(model, scen, noise=noise, duration=duration)
    pw, pd = ev.predict(white, hours), ev.predict(d.recipe, hours)
    jobs = [
        ("wood-berry", scen, r, hours, s) for r in (white, d.recipe) for s in range(args.wb_seeds)
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        out = list(pool.map(run, jobs))
    print(
        f"\nWood–Berry, {scen}, noise {noise}, {hours:g} h, {args.wb_seeds} seeds "
        f"(design {t_design:.1f} s)"
    )
    for name, pred, res in (
        ("white dither", pw, out[: args.wb_seeds]),
        ("design", pd, out[args.wb_seeds :]),
    ):
        right = sum(r["score"][0] for r in res)
        wrong = sum(r["score"][1] for r in res)
        tot = sum(sum(r["score"]) for r in res)
        print(
            f"  {name:<13} predicted {pred.decidable}/{pred.total}, measured right "
            f"{100 * right / tot:.1f} %, wrong {wrong}"
        )
    print(
        "  design:",
        {cv: [f"{s.family} {s.amplitude:.3g}" for s in c] for cv, c in d.recipe.signals.items()},
    )


if __name__ == "__main__":
    main()
