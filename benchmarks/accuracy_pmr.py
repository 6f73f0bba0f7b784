"""PMR verdict accuracy against data length and measurement noise, and the false-alarm rate.

Run:  .venv/bin/python benchmarks/accuracy_pmr.py [--seeds N] [--workers W]

Accuracy: the paper scenario is simulated with the default dither for each length and noise
level and diagnosed with the default settings; a verdict counts as right when it matches the
SPEC §3 truth table (the rule of ../shared/checks/pmr-paper: 36 verdicts per run). Also
counted: verdicts that name the wrong direction (worse than 'inconclusive').
False alarms: scenario `none`, 20 seeds, with and without noise: share of channels 'yes'.
"""

from __future__ import annotations

import argparse
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import mpmkit
from mpmkit.detection import estimate_pmr
from mpmkit.simulation import load_scenario

NOISE = {"none": None, "realistic": {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}}
# SPEC §3: what the data can show, plant relative to model (None: not visible)
TRUTH = {
    k: (v["gain"], v["dynamics"], v["delay"])
    for k, v in load_scenario("paper").visible_truth(mpmkit.mill()).items()
}


def score(channels: list[dict]) -> tuple[int, int, int]:
    """(right, wrong direction, total) over the 36 verdicts."""
    right = wrong = total = 0
    for c in channels:
        expected = TRUTH[(c["output"], c["input"])]
        flag = any(e not in (None, "none") for e in expected)
        total += 1
        right += (c["mismatch"] == "yes") == flag
        for part, want in zip(("gain", "dynamics", "delay"), expected, strict=True):
            got = c[part]["verdict"]
            total += 1
            if want is None:
                right += got in ("none", "inconclusive")
                wrong += got not in ("none", "inconclusive")
            else:
                right += got == want
                wrong += got not in (want, "inconclusive")
    return right, wrong, total


def run(job: tuple[str, float, str, int]) -> tuple:
    scenario, hours, noise, seed = job
    rec = mpmkit.simulate(scenario=scenario, hours=hours, seed=seed, noise=NOISE[noise])
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = estimate_pmr(rec)
    dt = time.perf_counter() - t0
    ch = res.channels()
    if scenario == "none":
        return job, sum(c["mismatch"] == "yes" for c in ch), len(ch), dt
    return job, *score(ch), dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds per cell of the accuracy table")
    ap.add_argument("--null-seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--hours", default="12,24,60,200")
    args = ap.parse_args()
    lengths = [float(h) for h in args.hours.split(",")]
    jobs = [("paper", h, n, s) for h in lengths for n in NOISE for s in range(args.seeds)]
    jobs += [("none", 60.0, n, 1000 + s) for n in NOISE for s in range(args.null_seeds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run, jobs))
    acc: dict = {}
    null: dict = {}
    for job, *vals in results:
        scen, h, n, _ = job
        if scen == "none":
            yes, tot, _ = vals
            a = null.setdefault(n, [0, 0])
            a[0] += yes
            a[1] += tot
        else:
            right, wrong, tot, _ = vals
            a = acc.setdefault((h, n), [0, 0, 0])
            a[0] += right
            a[1] += wrong
            a[2] += tot
    print(f"PMR verdict accuracy, paper scenario, default dither, {args.seeds} seeds per cell")
    print("(right / total of the 36 SPEC §3 verdicts per run; wrong = a wrong direction)")
    print(f"{'length [h]':>10}  " + "  ".join(f"{n + ' noise':>24}" for n in NOISE))
    for h in lengths:
        cells = []
        for n in NOISE:
            r, w, t = acc[(h, n)]
            cells.append(f"{100 * r / t:6.1f} % right, {w:3d} wrong")
        print(f"{h:>10g}  " + "  ".join(f"{c:>24}" for c in cells))
    print(f"\nscenario none, 60 h, {args.null_seeds} seeds: channels saying 'yes'")
    for n, (yes, tot) in null.items():
        print(f"  {n + ' noise':<16} {yes}/{tot} = {100 * yes / tot:.1f} %")
    times = sorted(r[-1] for r in results if r[0][1] == 60.0)
    if times:
        print(f"\ndiagnosis time of 60 h records: median {times[len(times) // 2]:.2f} s")
    print(f"wall time {time.perf_counter() - t0:.0f} s with {args.workers} workers")


if __name__ == "__main__":
    main()
