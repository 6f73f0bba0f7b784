"""The monitor on matched mill days with unmeasured disturbances: false model alarms and
the cost of an update against a fresh diagnosis.

    .venv/bin/python benchmarks/bench_monitor_disturbed.py [--seeds 2] [--first-seed 400]
        [--days 14] [--classes steps,drift,coloured]

Run it on one BLAS thread (OPENBLAS_NUM_THREADS=1), as the `mpmkit` command runs.

Plant = model, realistic noise (PSE = JT = 0.0005, SLEV = 0.05), the paper dither, 24-h
windows every hour. Three classes of disturbance at the plant output:
  steps:    PSE +0.002 at 80 h, SLEV +0.2 m³ at 150 h, JT +0.002 at 200 h;
  drift:    SLEV drifting 0.002 m³/h from 100 h, a random walk on PSE (1e-4 per sample);
  coloured: ARMA(1,1) (a = 0.95, c = 0.5) on every CV (innovations 3e-4, 3e-4, 0.03).
Every model alarm is false. The cost: CPU per update over the whole run (full-diagnosis
looks included), against a fresh time-domain diagnosis of one 24-h window of the same run.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from mpmkit.data import Record
from mpmkit.detection import estimate_pmr
from mpmkit.models import mill
from mpmkit.monitoring import Monitor, MonitorSettings
from mpmkit.simulation import Disturbance, simulate

NOISE = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
CLASSES = {
    "steps": (Disturbance("PSE", "step", 80.0, 0.002), Disturbance("SLEV", "step", 150.0, 0.2),
              Disturbance("JT", "step", 200.0, 0.002)),
    "drift": (Disturbance("SLEV", "drift", 100.0, 0.002), Disturbance.random_walk("PSE", 1e-4)),
    "coloured": (Disturbance.arma("PSE", 3e-4, 0.95, 0.5), Disturbance.arma("JT", 3e-4, 0.95, 0.5),
                 Disturbance.arma("SLEV", 0.03, 0.95, 0.5)),
}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--first-seed", type=int, default=400)
    ap.add_argument("--days", type=float, default=14.0)
    ap.add_argument("--classes", default=",".join(CLASSES), help="steps,drift,coloured")
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    settings = MonitorSettings(window="24h", every="1h")
    for name in a.classes.split(","):
        dist = CLASSES[name]
        false, days, ratios, looks = 0, 0.0, [], 0
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            rec = simulate(mill(), "none", "dither", duration=24.0 * a.days, seed=seed,
                           noise=NOISE, disturbances=dist)  # fmt: skip
            t0 = time.process_time()
            mon = Monitor(mill(), settings)
            mon.run(rec)
            per_update = (time.process_time() - t0) / max(mon.updates, 1)
            cut = (rec.time >= 120.0) & (rec.time < 144.0)
            day = Record(time=rec.time[cut], u=rec.u[cut], y=rec.y[cut], r=None, model=rec.model)
            t1 = time.process_time()
            estimate_pmr(day)
            fresh = time.process_time() - t1
            model = [x for x in mon.alarms if x.kind == "model"]
            false += len(model)
            days += a.days
            ratios.append(per_update / fresh)
            looks += sum(len(r.unconfirmed) > 0 for r in mon.results)
            names = [x.text().split(":")[0] for x in model]
            share = 100 * per_update / fresh
            print(f"  {name} seed {seed}: {len(model)} model alarms {names}; update "
                  f"{1000 * per_update:.0f} ms CPU, fresh 24-h diagnosis {fresh:.2f} s: "
                  f"{share:.1f} %")  # fmt: skip
        rate = 30 * false / days
        print(f"{name}: {false} false model alarms in {days:g} matched days ({rate:.2f} per "
              f"30 days); update cost {100 * np.median(ratios):.1f} % of a fresh diagnosis "
              f"(median over seeds); updates with a refused look {looks}")  # fmt: skip


if __name__ == "__main__":
    main()
