"""Memory and time of simulating, reading and diagnosing a long record (issue 13, item 28).

A year of the mill at 10 s (8,880 h: 3,196,800 rows × 9 columns, Parquet) is simulated
once (cached beside this script in .cache/), then each step runs in a fresh process under
``/usr/bin/time -v``: peak resident memory and wall time, against the same steps on a 60 h
record measured in the same run (the baseline; ratios printed). The first step is the
simulation itself, written to a scratch file (a year is to be simulated within 1.5 GB).

    .venv/bin/python benchmarks/bench_memory.py             # read + diagnose (minutes)
    .venv/bin/python benchmarks/bench_memory.py --read-only # only reading
    .venv/bin/python benchmarks/bench_memory.py --hours 888 # a tenth of the year
    .venv/bin/python benchmarks/bench_memory.py --faster 3  # a year of 3.3-s data
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CACHE = HERE / ".cache"
MPMKIT = [sys.executable, "-m", "mpmkit.cli"]
NOISE = "PSE=0.0005,JT=0.0005,SLEV=0.05"
#: A year of 10-s data is to be diagnosed within these (peak RSS, wall time).
TARGET_MB, TARGET_S = 1536, 60.0
READ = "import sys, mpmkit; r = mpmkit.read_record(sys.argv[1]); print(r.n_samples)"


def measured(cmd: list[str]) -> tuple[float, float]:
    """(peak RSS in MB, wall seconds) of ``cmd`` in a fresh process."""
    p = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{p.stderr[-2000:]}")
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr).group(1))
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", p.stderr)
    parts = [float(x) for x in wall.group(1).split(":")]
    seconds = sum(v * 60**k for k, v in enumerate(reversed(parts)))
    return rss / 1024, seconds


def record(hours: float) -> Path:
    CACHE.mkdir(exist_ok=True)
    path = CACHE / f"mill-{hours:g}h.parquet"
    if not path.exists():
        print(f"simulating {hours:g} h of the mill (cached in {path}) …", flush=True)
        cmd = [*MPMKIT, "simulate", "--hours", str(hours), "--noise", NOISE, "--seed", "1"]
        subprocess.run([*cmd, "--out", str(path)], check=True, capture_output=True)
    return path


def faster(path: Path, factor: int) -> Path:
    """The record sampled ``factor`` times faster: each row repeated at ts/``factor`` (the
    block means that reading takes are the rows themselves, so the diagnosis is the same)."""
    out = path.with_name(f"{path.stem}-x{factor}.parquet")
    if not out.exists():
        import numpy as np
        import pyarrow as pa
        import pyarrow.parquet as pq

        print(f"writing {out.name}: {path.name} sampled {factor}× faster …", flush=True)
        table = pq.read_table(path)
        t = table.column("time").to_numpy()
        dt = (t[1] - t[0]) / factor
        cols = {"time": t[0] + np.arange(t.size * factor) * dt}
        for name in table.column_names[1:]:
            cols[name] = np.repeat(table.column(name).to_numpy(), factor)
        fast = pa.table(cols).replace_schema_metadata(table.schema.metadata)
        pq.write_table(fast, out)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=8880.0, help="long record, h (a year)")
    ap.add_argument("--read-only", action="store_true", help="measure reading only")
    ap.add_argument(
        "--faster",
        type=int,
        default=1,
        metavar="N",
        help="the long record sampled N times faster than the model (3: a year of 3.3-s data, "
        "9.6 M rows), block-averaged on reading",
    )
    args = ap.parse_args()
    base, long = record(60.0), record(args.hours)
    if args.faster > 1:
        long = faster(long, args.faster)
    scratch = CACHE / "scratch.parquet"

    def simulate(p: Path) -> list[str]:
        hours = args.hours if p == long else 60.0
        return [*MPMKIT, "simulate", "--hours", str(hours), "--noise", NOISE, "--seed", "1",
                "--out", str(scratch), "--force"]  # fmt: skip

    steps = [] if args.read_only or args.faster > 1 else [("simulate", simulate)]
    steps.append(("read", lambda p: [sys.executable, "-c", READ, str(p)]))
    if not args.read_only:
        steps.append(("diagnose", lambda p: [*MPMKIT, "diagnose", str(p)]))
    print(f"{'step':<10}{'record':>12}{'peak RSS [MB]':>16}{'wall [s]':>11}{'× baseline':>22}")
    for name, cmd in steps:
        rb, tb = measured(cmd(base))
        rl, tl = measured(cmd(long))
        print(f"{name:<10}{'60 h':>12}{rb:>16.0f}{tb:>11.1f}")
        print(
            f"{name:<10}{f'{args.hours:g} h':>12}{rl:>16.0f}{tl:>11.1f}"
            f"{f'RSS {rl / rb:.1f}×, time {tl / tb:.1f}×':>22}"
        )
        if name == "simulate" and args.hours == 8880.0:
            ok = rl <= TARGET_MB
            print(
                f"a year simulated and written in {rl:.0f} MB and {tl:.1f} s: "
                f"{'meets' if ok else 'misses'} the target of ≤ {TARGET_MB} MB"
            )
        if name == "diagnose" and args.hours == 8880.0 and args.faster == 1:
            ok = rl <= TARGET_MB and tl <= TARGET_S
            print(
                f"a year diagnosed in {rl:.0f} MB and {tl:.1f} s: "
                f"{'meets' if ok else 'misses'} the target of ≤ {TARGET_MB} MB and ≤ {TARGET_S} s"
            )
    scratch.unlink(missing_ok=True)
    rows = round(args.hours * 360) * args.faster
    print(f"long record: {rows:,} rows × 9 columns = {rows * 9 * 8 / 2**20:.0f} MB of float64")


if __name__ == "__main__":
    main()
