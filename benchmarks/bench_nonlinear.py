"""Closed-loop speed on the nonlinear mill against the linear simulator, same run, same MPC.

    .venv/bin/python benchmarks/bench_nonlinear.py [--hours 60] [--repeat 3] [--plot FILE]

Prints steps/s (median of the repeats, recording included) of the linear loop (mill-2013
model as its own plant) and of the MPC on the 2013 circuit, and their ratio. With --plot,
draws the 60-h nonlinear run with a JT set-point step (trajectories, limits).
"""

from __future__ import annotations

import argparse
import statistics
import time

from mpmkit.models import mill_2013
from mpmkit.simulation import Excitation, simulate

NOISE = {"PSE": 0.0005, "JT": 0.0005, "SLEV": 0.05}


def _rate(repeat: int, **kw) -> float:
    rates = []
    for seed in range(repeat):
        wall = time.perf_counter()
        rec = simulate(seed=seed, noise=NOISE, **kw)
        rates.append(rec.n_samples / (time.perf_counter() - wall))
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--plot", default=None)
    a = ap.parse_args()
    model = mill_2013()
    simulate(model=model, plant="nonlinear-mill", hours=0.1)  # compile once, not timed
    lin = _rate(a.repeat, model=model, scenario="none", hours=a.hours)
    nl = _rate(a.repeat, model=model, plant="nonlinear-mill", hours=a.hours)
    n = round(a.hours / model.sample_time)
    print(f"{a.hours:g} h = {n} steps of 10 s, median of {a.repeat}, recording included")
    print(f"linear loop (model as plant):  {lin:10,.0f} steps/s  ({n / lin:.2f} s a run)")
    print(f"MPC on the 2013 circuit (ODE): {nl:10,.0f} steps/s  ({n / nl:.2f} s a run)")
    print(f"ratio nonlinear / linear: {nl / lin:.3f}")
    if a.plot:
        from mpmkit.report import plot_trajectories

        step = Excitation.step(cv="JT", to=0.35)
        rec = simulate(model=model, plant="nonlinear-mill", excitation=step, hours=a.hours,
                       noise=NOISE, seed=0)  # fmt: skip
        fig = plot_trajectories(rec, title="MPC on the 2013 circuit: JT set-point step")
        fig.savefig(a.plot, dpi=80)
        print(f"wrote {a.plot}; MV limit samples {rec.meta.get('mv_at_limits', {})}, "
              f"CV limit samples {rec.meta.get('cv_at_limits', {})}")  # fmt: skip


if __name__ == "__main__":
    main()
