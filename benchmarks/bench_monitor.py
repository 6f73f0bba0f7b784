"""Online monitoring on 14-day mill runs: time to alarm, start estimate, false alarms, cost.

    .venv/bin/python benchmarks/bench_monitor.py [--seeds 5] [--first-seed 0] [--days 14]
        [--excitation dither|prbs] [--window 24h] [--every 1h] [--kinds fault,null,noise]
        [--no-cost]

Realistic noise (PSE = JT = 0.0005, SLEV = 0.05). Per seed:
  fault: the JT/MFO gain falls 30 % at day 7: when the alarm fires after the change, what it
         names, and its estimated start against the truth;
  null:  plant = model: model alarms (false) and noise changes;
  noise: JT's measurement noise doubles at day 7: model alarms (should be none) and noise
         changes.
Then the cost: an hourly update of a 24-h window (the monitor primed, one hour fed) against
a fresh time-domain diagnosis of the same 24 h (`estimate_pmr`), and against a fresh
monitor over the same data (its own estimator from scratch); and `mpmkit monitor` over
the 14-day file, end to end.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from mpmkit.data import Record
from mpmkit.detection import estimate_pmr
from mpmkit.models import mill
from mpmkit.monitoring import Monitor, MonitorSettings
from mpmkit.simulation import ChannelMismatch, Scenario, simulate

NOISE = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}


def _record(kind: str, seed: int, days: float, excitation: str) -> Record:
    change = 24.0 * days / 2
    sc = "none"
    if kind == "fault":
        sc = Scenario("drop", (ChannelMismatch("JT", "MFO", gain=0.7, start=change),))
    rec = simulate(mill(), sc, excitation, duration=24.0 * days, seed=seed, noise=NOISE)
    if kind == "noise":
        y = rec.y.copy()
        later = rec.time >= change
        rng = np.random.default_rng(1000 + seed)
        y[later, 1] += rng.standard_normal(later.sum()) * NOISE["JT"] * np.sqrt(3.0)
        rec = Record(time=rec.time, u=rec.u, y=y, r=rec.r, model=rec.model, meta=rec.meta)
    return rec


def _median(xs):
    return statistics.median(xs) if xs else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--days", type=float, default=14.0)
    ap.add_argument("--excitation", default="dither", choices=("dither", "prbs"))
    ap.add_argument("--window", default="24h")
    ap.add_argument("--every", default="1h")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--kinds", default="fault,null,noise", help="which runs per seed")
    ap.add_argument("--no-cost", action="store_true", help="skip the cost measurements")
    a = ap.parse_args()
    settings = MonitorSettings(window=a.window, every=a.every)
    change = 24.0 * a.days / 2
    warnings.simplefilter("ignore")
    delays, starts, wrong, implied = [], [], 0, []
    false_total = noise_model_alarms = noise_found = null_noise = 0
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        for kind in a.kinds.split(","):
            rec = _record(kind, seed, a.days, a.excitation)
            mon = Monitor(mill(), settings)
            mon.run(rec)
            implied += [w.false_alarms_per_30_days for w in mon.results]
            model = [x for x in mon.alarms if x.kind == "model"]
            noise = [x for x in mon.alarms if x.kind == "noise"]
            if kind == "fault":
                right = [x for x in model if (x.output, x.input, x.parameter, x.direction)
                         == ("JT", "MFO", "gain", "lower") and x.raised_at > change]  # fmt: skip
                wrong += len(model) - len(right)
                if right:
                    delays.append(right[0].raised_at - change)
                    starts.append(right[0].start - change)
                print(f"seed {seed} fault: " + ("; ".join(x.text() for x in mon.alarms) or
                      "no alarm"), flush=True)  # fmt: skip
            elif kind == "null":
                false_total += len(model)
                null_noise += len(noise)
                print(f"seed {seed} null: {len(model)} model alarms, {len(noise)} noise "
                      f"changes {[x.text() for x in mon.alarms]}", flush=True)  # fmt: skip
            else:
                noise_model_alarms += len(model)
                noise_found += any(x.output == "JT" and x.direction == "noisier" for x in noise)
                print(f"seed {seed} noise: {len(model)} model alarms; "
                      f"{'; '.join(x.text() for x in mon.alarms)}", flush=True)  # fmt: skip
    n = a.seeds
    days_total = n * a.days
    print(
        f"\n{a.excitation}, {a.days:g} days, {a.window} windows every {a.every}, {n} seeds:\n"
        f"  fault: alarm JT/MFO gain lower in {len(delays)}/{n}; hours after the change: "
        f"median {_median(delays):.1f} (all {[round(d, 1) for d in delays]}); estimated start "
        f"minus true: {[round(s, 1) for s in starts]} h; other model alarms {wrong}\n"
        f"  null: {false_total} model alarms in {days_total:g} days "
        f"({30 * false_total / days_total:.2f} per 30 days); noise changes {null_noise}\n"
        f"  noise doubled on JT: {noise_model_alarms} model alarms; noise change named in "
        f"{noise_found}/{n}\n"
        f"  implied false model alarms per 30 days (the intervals' bound): median "
        f"{_median(implied):.3g}"
    )
    if not a.no_cost:
        _cost(settings, a)


def _cost(settings: MonitorSettings, a) -> None:
    rec = _record("null", 0, a.days, a.excitation)
    mon = Monitor(mill(), settings)
    per = mon.n_every
    start_n = mon.n_warm + mon.n_window + 5 * per
    mon.feed(rec.u[:start_n], rec.y[:start_n], rec.time[:start_n])
    upd = []
    k = start_n
    for _ in range(50):
        t0 = time.perf_counter()
        mon.feed(rec.u[k : k + per], rec.y[k : k + per], rec.time[k : k + per])
        upd.append(time.perf_counter() - t0)
        k += per
    day = slice(k - mon.n_window, k)
    window = Record(time=rec.time[day] - rec.time[day][0], u=rec.u[day], y=rec.y[day],
                    r=rec.r[day], model=rec.model, meta=rec.meta)  # fmt: skip
    fresh = []
    for _ in range(3):
        t0 = time.perf_counter()
        estimate_pmr(window)
        fresh.append(time.perf_counter() - t0)
    mine = []
    span = slice(k - mon.n_window - mon.n_warm, k)
    for _ in range(3):
        t0 = time.perf_counter()
        Monitor(mill(), settings).feed(rec.u[span], rec.y[span], rec.time[span])
        mine.append(time.perf_counter() - t0)
    u, f, m = _median(upd), _median(fresh), _median(mine)
    print(
        f"  cost: hourly update {1e3 * u:.2f} ms (median of 50); fresh time-domain diagnosis "
        f"of the window {f:.2f} s (median of 3): {100 * u / f:.3f} %; a fresh monitor over "
        f"the same data {1e3 * m:.1f} ms: {100 * u / m:.1f} %"
    )
    with tempfile.TemporaryDirectory() as d:
        path = rec.write(Path(d) / "14d.parquet")
        t0 = time.perf_counter()
        run = subprocess.run(
            [sys.executable, "-m", "mpmkit", "monitor", str(path), "--window", settings.window,
             "--every", settings.every, "--quiet"],
            capture_output=True, text=True,
        )  # fmt: skip
        wall = time.perf_counter() - t0
    said = run.stdout.strip().splitlines()[-1] if run.stdout.strip() else run.stderr[-300:]
    print(f"  mpmkit monitor over the {a.days:g}-day file: {wall:.1f} s, exit {run.returncode}: "
          f"{said}")  # fmt: skip


if __name__ == "__main__":
    main()
