"""The monitor on delay changes of the mill: time to alarm, what it names, its start.

    .venv/bin/python benchmarks/bench_monitor_delays.py [--seeds 10] [--first-seed 200]
        [--excitation prbs|dither] [--after 36]

Realistic noise (PSE = JT = 0.0005, SLEV = 0.05). Per seed and case the plant's channel
changes at day 7 (168 h) and the record runs ``--after`` hours on; a matched run of the
same length counts false model alarms. Beside each case, the full diagnosis of the
post-change data (12 h of it, warm-up before the change) says whether it decides the
change at all: the monitor should not miss what that decides.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import numpy as np

from mpmkit.data import Record
from mpmkit.detection import PMRSettings, estimate_pmr
from mpmkit.models import mill
from mpmkit.monitoring import Monitor, MonitorSettings
from mpmkit.simulation import ChannelMismatch, Scenario, simulate

NOISE = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
CHANGE = 168.0
CASES = {"PSE/CFF delay +8": ("PSE", "CFF", 8), "PSE/SFW delay +2": ("PSE", "SFW", 2)}


def _full_decides(rec: Record, out: str, inp: str, hours: float) -> str:
    """The full diagnosis's delay word on ``hours`` after the change (6 h warm-up)."""
    cut = (rec.time >= CHANGE - 6.0) & (rec.time < CHANGE + hours)
    part = Record(time=rec.time[cut], u=rec.u[cut], y=rec.y[cut], r=None, model=rec.model)
    res = estimate_pmr(part, PMRSettings(warmup=6.0))
    ch = next(c for c in res.channels() if (c["output"], c["input"]) == (out, inp))
    return ch["delay"]["verdict"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=200)
    ap.add_argument("--excitation", default="prbs", choices=("prbs", "dither"))
    ap.add_argument("--after", type=float, default=36.0)
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    duration = CHANGE + a.after
    settings = MonitorSettings(window="24h", every="1h")
    print(f"mill, {a.excitation}, change at {CHANGE:g} h, record {duration:g} h, seeds "
          f"{a.first_seed}..{a.first_seed + a.seeds - 1}")  # fmt: skip
    for name, (out, inp, samples) in CASES.items():
        lags, right, full_12, cpu = [], 0, 0, []
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            change = ChannelMismatch(out, inp, delay_shift=samples * 10 / 3600, start=CHANGE)
            rec = simulate(mill(), Scenario("d", (change,)), a.excitation, duration=duration,
                           seed=seed, noise=NOISE)  # fmt: skip
            t0 = time.process_time()
            mon = Monitor(mill(), settings)
            mon.run(rec)
            cpu.append((time.process_time() - t0) / max(mon.updates, 1))
            model = [x for x in mon.alarms if x.kind == "model" and x.raised_at > CHANGE]
            first = model[0] if model else None
            named = None if first is None else (first.output, first.input, first.parameter)
            ok = named == (out, inp, "delay") and first.direction == "longer"
            right += ok
            lag = first.raised_at - CHANGE if first is not None else float("inf")
            lags.append(lag)
            full_12 += _full_decides(rec, out, inp, 12.0) == "longer"
            start = f"{first.start:.1f}" if first is not None and first.start is not None else "-"
            early = sum(x.raised_at <= CHANGE for x in mon.alarms if x.kind == "model")
            print(
                f"  {name} seed {seed}: alarm {lag:.0f} h after, "
                f"{first.text().split(':')[0] if first else 'none'}, start {start} h; "
                f"false before the change {early}"
            )
        within = sum(x <= 12.0 for x in lags)
        print(f"{name}: right channel/parameter/direction {right}/{a.seeds}; alarm within 12 h "
              f"{within}/{a.seeds}; median {statistics.median(lags):.0f} h; the full diagnosis "
              f"of 12 h after the change decides it on {full_12}/{a.seeds}; CPU per update "
              f"{1000 * np.median(cpu):.0f} ms")  # fmt: skip


if __name__ == "__main__":
    main()
