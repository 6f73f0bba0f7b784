"""Coverage of the 95 % intervals of every channel parameter, both estimators (Monte Carlo).

Run:  .venv/bin/python benchmarks/coverage_pmr.py [--seeds 50] [--hours 24] [--excitation dither]

The mill's paper scenario with realistic measurement noise is simulated for ``--seeds``
seeds; each record is diagnosed by the time-domain and the spectral estimate. For every
channel and parameter (gain ratio K_p/K_m, time-constant ratio τ_p/τ_m or the plant pole
α_p of an integrating channel, delay difference θ_p − θ_m) it counts how often a finite
interval holds the true value. A parameter is *estimated* when the median half-width of its
interval is below 1.96 × 20 % of its true value (for the delay: below 2 samples) — a
property of the data, not of one run, so no selection on the estimate biases the count.
Calibrated intervals cover 90–98 % of the time. Parameters whose truth sits on a bound of
the fit (the pole α_p ≥ 0 of an integrating channel, a delay difference when the model's
delay is 0) have one-sided intervals that cover more: they are listed, not judged.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import mpmkit
from mpmkit.detection import PMRSettings, estimate_pmr
from mpmkit.simulation import Excitation, load_scenario

NOISE = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
PARTS = ("gain", "dynamics", "delay")


def truth_of(model, plant, integrating: bool, i: int, j: int) -> dict[str, float]:
    e, p = model.G[i, j], plant.G[i, j]
    if integrating:
        return {"gain": p.k / e.k, "dynamics": p.alpha, "delay": p.theta - e.theta}
    return {
        "gain": p.static_gain / e.static_gain,
        "dynamics": p.time_constant / e.time_constant,
        "delay": p.theta - e.theta,
    }


def run(job: tuple) -> list[tuple]:
    seed, hours, excitation, hold, estimators = job
    model = mpmkit.mill()
    plant = load_scenario("paper").plant(model)
    exc = Excitation(kind="prbs", prbs_hold=hold) if excitation == "prbs" else excitation
    rec = mpmkit.simulate(scenario="paper", excitation=exc, hours=hours, seed=seed, noise=NOISE)
    rows = []
    for est in estimators:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = estimate_pmr(rec, PMRSettings(estimator=est))
        for i, j, _ in model.G:
            f = res.fits[i][j]
            truth = truth_of(model, plant, f.integrating, i, j)
            bound = {"gain": False, "dynamics": f.integrating, "delay": model.G[i, j].theta == 0}
            for part in PARTS:
                lo, hi = getattr(f, part).ci
                ok = math.isfinite(lo) and math.isfinite(hi)
                half = (hi - lo) / 2 if ok else math.inf
                scale = model.sample_time if part == "delay" else abs(truth[part])
                rows.append(
                    (
                        est,
                        i,
                        j,
                        part,
                        ok,
                        ok and lo <= truth[part] <= hi,
                        half / scale,
                        bound[part],
                    )
                )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--excitation", default="dither", choices=["dither", "prbs"])
    ap.add_argument("--prbs-hold", type=int, default=180, help="samples (180 = 30 min)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--estimators", default="time,spectral")
    args = ap.parse_args()
    t0 = time.perf_counter()
    ests = tuple(args.estimators.split(","))
    jobs = [(s, args.hours, args.excitation, args.prbs_hold, ests) for s in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = [r for part in pool.map(run, jobs) for r in part]
    model = mpmkit.mill()
    print(
        f"Coverage of 95 % intervals, mill paper scenario, realistic noise, {args.hours:g} h "
        f"{args.excitation}, {args.seeds} seeds (covered / runs with a finite interval; "
        "b: truth on a bound, w: too weakly estimated to judge)"
    )
    print(f"{'channel':<10}{'estimator':<10}" + "".join(f"{p:>22}" for p in PARTS))
    worst = {}
    for est in ests:
        for i, j, _ in model.G:
            cells = []
            for part in PARTS:
                sel = [r for r in rows if r[:4] == (est, i, j, part) and r[4]]
                n, hit = len(sel), sum(r[5] for r in sel)
                halves = sorted(r[6] for r in sel)
                limit = 2.0 if part == "delay" else 1.96 * 0.2
                estimated = n >= 10 and halves[n // 2] <= limit
                at_bound = bool(sel) and sel[0][7]
                tag = "b" if at_bound else (" " if estimated else "w")
                if estimated and not at_bound:
                    worst.setdefault(est, []).append(hit / n)
                cells.append(f"{100 * hit / max(n, 1):5.1f} % ({hit:>2}/{n:<2}){tag}")
            name = f"{model.outputs[i].name}/{model.inputs[j].name}"
            print(f"{name:<10}{est:<10}" + "".join(f"{c:>22}" for c in cells))
    for est, cov in worst.items():
        inside = sum(0.90 <= c <= 0.98 for c in cov)
        print(
            f"{est}: {inside}/{len(cov)} estimated parameters off a bound within 90–98 %; range "
            f"{100 * min(cov):.1f}–{100 * max(cov):.1f} %"
        )
    print(f"wall time {time.perf_counter() - t0:.0f} s with {args.workers} workers")


if __name__ == "__main__":
    main()
