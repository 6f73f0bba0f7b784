"""Closed-loop steps per second of the mill case (paper scenario, dither), against baselines.

Run:  .venv/bin/python benchmarks/bench_closed_loop.py [--hours H] [--repeat R]

Baselines measured in the same run, on the same problem and the same QP:
- ``plain warm``: a readable loop — MPC.solve (daqp workspace kept, warm-started), plant and
  model advanced by their own state-space products, one row recorded per step;
- ``cold``: the same loop with a fresh ``daqp.solve`` (no workspace, no warm start) each step.
The figure for mpmkit is `mpmkit.simulate`, recording included.
"""

from __future__ import annotations

import argparse
import time

import daqp
import numpy as np

import mpmkit
from mpmkit.control import MPC
from mpmkit.simulation import Excitation, load_scenario


def baseline(hours: float, seed: int, cold: bool) -> float:
    model = mpmkit.mill()
    plant = load_scenario("paper").plant(model)
    mpc = MPC(model)
    ssp, ssm = plant.G.realize(model.sample_time), mpc.ss
    n = round(hours / model.sample_time)
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])
    r = Excitation().setpoints(model, n, rng) - model.y_op
    xp, xm, u = np.zeros(ssp.n_states), np.zeros(ssm.n_states), np.zeros(3)
    rows = np.empty((n, 9))
    t0 = time.perf_counter()
    for k in range(n):
        y = ssp.C @ xp
        d_hat = y - ssm.C @ xm
        if cold:
            p = mpc.free_response(xm, u, d_hat)
            f = mpc.linear_term(p, r[k])
            lo, hi = mpc.bounds(u, p)
            x, _, flag, _ = daqp.solve(mpc.H, f, mpc.A_con, hi, lo, mpc.sense)
            assert flag > 0
            du = x[:3]
        else:
            du = mpc.solve(xm, u, d_hat, r[k], k).du
        u = u + du
        rows[k, :3], rows[k, 3:6], rows[k, 6:] = u, y, r[k]
        xp = ssp.A @ xp + ssp.B @ u
        xm = ssm.A @ xm + ssm.B @ u
    return n / (time.perf_counter() - t0)


def ours(hours: float, seed: int) -> float:
    t0 = time.perf_counter()
    rec = mpmkit.simulate(scenario="paper", excitation="dither", hours=hours, seed=seed)
    return rec.n_samples / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    res = {"mpmkit.simulate": [], "plain warm": [], "cold": []}
    for rep in range(args.repeat):
        res["mpmkit.simulate"].append(ours(args.hours, rep))
        res["plain warm"].append(baseline(args.hours, rep, cold=False))
        res["cold"].append(baseline(min(args.hours, 10.0), rep, cold=True))
    best = {k: max(v) for k, v in res.items()}
    n = round(args.hours / mpmkit.mill().sample_time)
    print(f"closed loop, mill, paper scenario, dither, {args.hours:g} h = {n} steps")
    print(f"best of {args.repeat} runs (the cold loop runs at most 10 h)")
    for k, v in best.items():
        print(f"  {k:<16} {v:>10,.0f} steps/s")
    print(f"ratio mpmkit / plain warm loop: {best['mpmkit.simulate'] / best['plain warm']:.2f}")
    print(f"ratio mpmkit / cold QP loop:    {best['mpmkit.simulate'] / best['cold']:.2f}")


if __name__ == "__main__":
    main()
