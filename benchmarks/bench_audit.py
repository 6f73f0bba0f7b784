"""Time of a site-wide audit (``mpmkit audit``) against the number of controllers, on the
local pool and on a local Dask cluster, in the same run.

N simulated controllers × 24 h (half the mill with a random one-channel change, half the
Wood–Berry column; noise as in the case studies; cached in .cache/audit/) are audited with
``--force`` at N = 10, 25 and 50; each line prints the wall time, the time per controller
and the ratio to the smallest N's per-controller time (1.0: linear in controllers).

    .venv/bin/python benchmarks/bench_audit.py              # pool and Dask, 10/25/50
    .venv/bin/python benchmarks/bench_audit.py --sizes 50   # just 50
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CACHE = HERE / ".cache" / "audit"
MILL_NOISE = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
WB_NOISE = {"XD": 0.01, "XB": 0.01}


def controllers(n: int) -> list[str]:
    """``n`` controllers' data files (simulated once, cached), their site entries."""
    from mpmkit.models import mill, wood_berry
    from mpmkit.simulation import ChannelMismatch, Scenario, simulate

    CACHE.mkdir(parents=True, exist_ok=True)
    entries = []
    rng = np.random.default_rng(2026)
    for k in range(n):
        model, noise = (mill(), MILL_NOISE) if k % 2 == 0 else (wood_berry(), WB_NOISE)
        path = CACHE / f"c{k:03d}.parquet"
        if not path.exists():
            i, j = rng.integers(len(model.outputs)), rng.integers(len(model.inputs))
            change = ChannelMismatch(model.outputs[i].name, model.inputs[j].name,
                                     gain=float(rng.uniform(0.6, 1.4)))  # fmt: skip
            rec = simulate(model, Scenario(f"c{k}", (change,)), "dither", hours=24, seed=k,
                           noise=noise)  # fmt: skip
            rec.write(path)
        name = "mill" if k % 2 == 0 else "wood-berry"
        entries.append(f'[[controller]]\nname = "c{k:03d}"\nmodel = "{name}"\ndata = "{path}"\n')
    return entries


def site(n: int, entries: list[str]) -> Path:
    path = CACHE / f"site-{n}.toml"
    path.write_text('[audit]\nname = "bench"\n\n' + "\n".join(entries[:n]), encoding="utf-8")
    return path


def main() -> None:
    from mpmkit.audit import run_audit

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10,25,50", help="controller counts")
    ap.add_argument("--workers", type=int, default=2, help="pool processes and Dask workers")
    ap.add_argument("--no-dask", action="store_true", help="the local pool only")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    entries = controllers(max(sizes))
    print(f"{'runner':<8}{'controllers':>12}{'wall [s]':>10}{'s / controller':>16}"
          f"{'× smallest':>12}")  # fmt: skip
    runners = ["pool"] + ([] if args.no_dask else ["dask"])
    for runner in runners:
        first = None
        cluster = client = None
        if runner == "dask":
            from distributed import Client, LocalCluster

            cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1,
                                   host="127.0.0.1", dashboard_address=None)  # fmt: skip
            client = Client(cluster)
        try:
            for n in sizes:
                out = CACHE / f"out-{runner}-{n}"
                t = time.perf_counter()
                how = {"workers": args.workers} if runner == "pool" else {"scheduler": client}
                result = run_audit(site(n, entries), out, force=True, **how)
                wall = time.perf_counter() - t
                failed = sum(1 for r in result.rows if r.get("error"))
                per = wall / n
                first = first or per
                print(f"{runner:<8}{n:>12}{wall:>10.1f}{per:>16.2f}{per / first:>12.2f}"
                      + (f"  ({failed} failed)" if failed else ""), flush=True)  # fmt: skip
        finally:
            if client is not None:
                client.close()
                cluster.close()


if __name__ == "__main__":
    main()
