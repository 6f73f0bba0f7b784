"""Campaign throughput: cases per second with 1 and 2 local workers and on Dask.

Run:  .venv/bin/python benchmarks/bench_campaign.py [--cases N] [--hours H]

Each case simulates a dither run (PMR) and a step run (partial correlation) of H hours and
diagnoses both. The 1-worker run is the baseline of the scaling ratios; the Dask run uses a
`distributed.LocalCluster` of 2 single-threaded worker processes (startup not timed).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from mpmkit.campaign import CampaignSettings, run_campaign


def timed(n: int, hours: float, **kw) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_campaign(
            CampaignSettings(n, 1, (hours,)), Path(tmp) / "c.parquet", progress=False, **kw
        )
        return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=12)
    ap.add_argument("--hours", type=float, default=60.0)
    args = ap.parse_args()
    one = timed(args.cases, args.hours, workers=1)
    two = timed(args.cases, args.hours, workers=2)
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            dask = timed(args.cases, args.hours, scheduler=client)
    print(f"campaign of {args.cases} cases of {args.hours:g} h (dither + step run each)")
    print(f"  local, 1 worker    {one:6.3f} cases/s")
    print(f"  local, 2 workers   {two:6.3f} cases/s   scaling {two / one:4.2f}x")
    print(f"  Dask, 2 workers    {dask:6.3f} cases/s   scaling {dask / one:4.2f}x")


if __name__ == "__main__":
    main()
