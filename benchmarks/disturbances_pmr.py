"""Verdicts under coloured disturbances, and what routine operating data (no dither) decide.

Run:  .venv/bin/python benchmarks/disturbances_pmr.py [--seeds N] [--workers W]

Coloured: the mill's paper scenario, 24 h of the default dither, realistic measurement
noise (PSE = JT = 0.0005, SLEV = 0.05) plus two unmeasured output disturbances that are not
white: a random walk on PSE (ore hardness drifting; increments 1e-4 per 10 s sample, about
0.01 over a day) and ARMA(1,1) noise on JT (innovation 3e-4, pole 0.95, zero 0.5: a
standard deviation of about 0.0014). Each record is diagnosed by the time-domain estimate
with its AR noise model (the default), the same fit with the noise taken as white, and the
spectral estimate. Routine: the same plant, noise and disturbances with the set-points
held (no dither at all), 1 and 7 days, time-domain estimate.

A verdict is right when it matches the scenario's visible truth, wrong when it names
another direction, otherwise inconclusive (the scoring of benchmarks/accuracy_pmr.py).
"""

from __future__ import annotations

import argparse
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import mpmkit
from accuracy_pmr import score
from mpmkit.detection import PMRSettings, estimate_pmr
from mpmkit.simulation import Disturbance, Excitation, load_scenario

NOISE = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
DISTURBANCES = (Disturbance.random_walk("PSE", 1e-4), Disturbance.arma("JT", 3e-4, 0.95, 0.5))
SETTINGS = {
    "time (AR noise model)": PMRSettings(),
    "time (white noise)": PMRSettings(noise_model=False),
    "spectral": PMRSettings(estimator="spectral"),
}


def run(job: tuple) -> tuple:
    study, hours, seed = job
    exc = Excitation(kind="dither", sigma={}) if study == "routine" else "dither"
    rec = mpmkit.simulate(
        scenario="paper",
        excitation=exc,
        hours=hours,
        seed=seed,
        noise=NOISE,
        disturbances=DISTURBANCES,
    )
    truth = load_scenario("paper").visible_truth(rec.model)
    names = list(SETTINGS) if study == "coloured" else ["time (AR noise model)"]
    out = {}
    for name in names:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = estimate_pmr(rec, SETTINGS[name])
        out[name] = score(res.channels(), truth)
    return job, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    t0 = time.perf_counter()
    jobs = [("coloured", 24.0, s) for s in range(args.seeds)]
    jobs += [("routine", h, 100 + s) for h in (24.0, 168.0) for s in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run, jobs))
    cells: dict = {}
    for (study, hours, _), out in results:
        for name, (r, w, u) in out.items():
            c = cells.setdefault((study, hours, name), [0, 0, 0])
            c[0] += r
            c[1] += w
            c[2] += u
    print(f"{args.seeds} seeds per cell; right / wrong / inconclusive of the 36 verdicts")
    print(f"{'study':<10}{'days':>5}  {'estimator':<24}{'right':>8}{'wrong':>7}{'incon.':>8}")
    for (study, hours, name), (r, w, u) in cells.items():
        tot = r + w + u
        print(
            f"{study:<10}{hours / 24:>5g}  {name:<24}{100 * r / tot:7.1f}%{w:>7d}"
            f"{100 * u / tot:7.1f}%"
        )
    print(f"wall time {time.perf_counter() - t0:.0f} s with {args.workers} workers")


if __name__ == "__main__":
    main()
