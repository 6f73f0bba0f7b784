"""Is the control answer right? Relevance verdicts against true costs, and the predicted
whole-plant impact interval against the cost measured in the MPC's constrained loop.

Run:  .venv/bin/python benchmarks/relevance_accuracy.py [--plants mill,wood-berry,lv]
          [--seeds 10] [--cases 20] [--hours 24] [--holds 400] [--part decisive,coverage]

**Decisive** (``--seeds`` seeds, matched plant and the plant's mismatch scenario, realistic
noise, the model's default dither): each day diagnosed as ``mpmkit diagnose`` does
(control tolerances). Per channel the relevance word is scored against the true cost rise
of that channel's change alone (same profile, `mpmkit.report._control.control_run`):
wrong when the truth is above 1.5 × the threshold and the word is ``harmless``, or below
0.67 × and it is ``matters``. Beside it: gain, dynamics and delay words against the
scenario's truth under the same bands (wrong = another direction).

**Coverage** (``--cases`` random plants: every channel's gain and time constant × e^{N(0,
0.15²)}, delay + N(0, 0.7²) samples, integrating channels' poles kept): a noisy day is
diagnosed; then the model as plant and the true plant each run under the MPC (daqp, limits
active) with the same random-step set-points of the answer's profile and the same white
noise as the day, ``--holds`` mean holds long, and the measured rise of the MPC's cost
(on the measured CVs) must lie in the predicted 95 % interval in 90–98 % of the cases.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from mpmkit.cases import model_spec, model_tuning
from mpmkit.control import MPC
from mpmkit.diagnosis import diagnose_record
from mpmkit.report._control import control_run
from mpmkit.simulation import (
    ChannelMismatch,
    Scenario,
    channel_truth,
    load_scenario,
    simulate,
)
from mpmkit.verdicts import INCONCLUSIVE
from relevance_edges import MODELS, setpoints

NOISE = {
    "mill": {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05},
    "wood-berry": {"XD": 0.03, "XB": 0.015},
    "lv": {"yD": 0.01, "xB": 0.01},
}
SCENARIO = {
    "mill": "paper",
    "wood-berry": "wood-berry-drift",
    "lv": Scenario(
        "lv-drift",
        (ChannelMismatch("yD", "L", gain=1.1), ChannelMismatch("xB", "V", delay_shift=5.0)),
        "yD/L gain x 1.1, xB/V delay + 1 sample",
    ),
}


def _quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


def decisive(plant: str, seeds: int, hours: float) -> None:
    spec = model_spec(MODELS[plant])
    model, tuning = spec.model, model_tuning(spec)
    for scen_name in ("none", SCENARIO[plant]):
        scen = load_scenario(scen_name) if isinstance(scen_name, str) else scen_name
        plant_model = scen.plant(model)
        decided = wrong = words_wrong = words = 0
        t0 = time.perf_counter()
        for seed in range(100, 100 + seeds):
            rec = _quiet(
                simulate, model, scen, "dither", hours=hours, seed=seed,
                noise=NOISE[plant], tuning=tuning,
            )  # fmt: skip
            run = control_run(rec, plant_model)
            s = run.score()
            decided += s["right"] + s["wrong"] + s["unscored"]
            wrong += s["wrong"]
            tol = run.answer.table.tolerances()
            truth = channel_truth(model, plant_model, tol, ratios=False)
            for c in run.diagnosis.pmr.channels():
                want = truth[(c["output"], c["input"])]
                for part in ("gain", "dynamics", "delay"):
                    got = c[part]["verdict"]
                    if got in (INCONCLUSIVE, "none") and want[part] in (None, "none"):
                        continue
                    words += got != INCONCLUSIVE
                    words_wrong += got not in (INCONCLUSIVE, want[part] or "none")
        n_ch = sum(e is not None for _, _, e in model.G)
        print(
            f"{plant} {scen.name:18s} {seeds} seeds: {decided / seeds:.1f}/{n_ch} relevance "
            f"verdicts per day, {wrong} wrong; parameter words decided beyond 'none' "
            f"{words}, wrong {words_wrong} ({time.perf_counter() - t0:.0f} s)"
        )


def _random_scenario(model, rng) -> Scenario:
    chans = []
    for i, j, e in model.G:
        if e is None:
            continue
        integ = e.alpha * model.sample_time * 1e4 < 0.1 * 2 * math.pi
        shift = max(rng.normal(0.0, 0.7) * model.sample_time, -e.theta)
        chans.append(
            ChannelMismatch(
                model.outputs[i].name,
                model.inputs[j].name,
                gain=float(math.exp(rng.normal(0.0, 0.15))),
                time_constant=1.0 if integ else float(math.exp(rng.normal(0.0, 0.15))),
                delay_shift=float(shift),
            )
        )
    return Scenario("random", tuple(chans), "random")


def _measured_rise(model, tuning, plant, profile, noise, holds, seed) -> tuple[float, float]:
    """The measured rise and its standard error (ten batch means of the same run)."""
    mpc = MPC(model, tuning)
    rng = np.random.default_rng(seed)
    n = int(holds * profile.hold)
    r = setpoints(model, profile, n, rng)
    v = rng.standard_normal(r.shape) * np.array([noise[k] for k in model.output_names])
    q, w = mpc.tuning.weights(model)
    costs = []
    for G in (model.G, plant.G):
        res = mpc.closed_loop(G.realize(model.sample_time)).run(r, v)
        e = r - (res.y + v)
        if not np.all(np.isfinite(e)) or np.abs(e).max() > 1e6:
            return math.inf, 0.0
        costs.append(e**2 @ q + res.du**2 @ w)
    batches = [c[: n - n % 10].reshape(10, -1).mean(axis=1) for c in costs]
    ratios = batches[1] / batches[0] - 1
    return float(costs[1].mean() / costs[0].mean() - 1), float(ratios.std(ddof=1) / math.sqrt(10))


def _expected_rise(model, tuning, plant, profile, noise) -> float:
    """The exact expectation of the measured rise: the linear loop on the true plant, the
    answer's set-points and the true (white) noise."""
    from mpmkit.relevance import Disturbance, LinearController, OperatingProfile

    lc = LinearController.of(MPC(model, tuning))
    prof = OperatingProfile(
        profile.setpoint_std,
        profile.hold,
        {k: Disturbance(s) for k, s in noise.items()},
        profile.scale,
        tuple(profile.setpoint_std),
        True,
    )
    sh = prof.shaping(model, lc.w)
    if not lc.stable(plant.G):
        return math.inf
    J0 = float(lc.cost(lc.plant_response(model.G), *sh))
    return float(lc.cost(lc.plant_response(plant.G), *sh)) / J0 - 1


def coverage(plant: str, cases: int, hours: float, holds: int) -> None:
    spec = model_spec(MODELS[plant])
    model, tuning = spec.model, model_tuning(spec)
    rng = np.random.default_rng(2026)
    inside = total = inside_exp = inside_se = 0
    t0 = time.perf_counter()
    for case in range(cases):
        scen = _random_scenario(model, rng)
        rec = _quiet(
            simulate, model, scen, "dither", hours=hours, seed=500 + case,
            noise=NOISE[plant], tuning=tuning,
        )  # fmt: skip
        diag = _quiet(diagnose_record, rec, "pmr")
        imp = diag.control.impact
        true_plant, prof = scen.plant(model), diag.control.profile
        measured, se = _measured_rise(model, tuning, true_plant, prof, NOISE[plant], holds, case)
        expected = _expected_rise(model, tuning, true_plant, prof, NOISE[plant])
        lo, hi = imp.interval
        ok = lo <= measured <= hi
        inside += ok
        inside_exp += lo <= expected <= hi
        inside_se += lo - 2 * se <= measured <= hi + 2 * se
        total += 1
        print(
            f"  {plant} case {case:2d}: predicted {100 * imp.cost_increase:+7.2f} % "
            f"[{100 * lo:+7.2f}, {100 * hi:+7.2f}] measured {100 * measured:+7.2f} % "
            f"(± {100 * se:.2f} s.e.) {'in' if ok else 'OUT'}; expected "
            f"{100 * expected:+7.2f} % {'in' if lo <= expected <= hi else 'OUT'}"
        )
    print(
        f"{plant}: measured rise inside the predicted 95 % interval in {inside}/{total} "
        f"({100 * inside / total:.0f} %), within it ± 2 measurement s.e. {inside_se}/{total}; "
        f"the exact expectation inside in {inside_exp}/{total} "
        f"({time.perf_counter() - t0:.0f} s)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", default="mill,wood-berry,lv")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--cases", type=int, default=20)
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--holds", type=int, default=400)
    ap.add_argument("--part", default="decisive,coverage")
    args = ap.parse_args()
    for plant in args.plants.split(","):
        if "decisive" in args.part:
            decisive(plant, args.seeds, args.hours)
        if "coverage" in args.part:
            coverage(plant, args.cases, args.hours, args.holds)


if __name__ == "__main__":
    main()
