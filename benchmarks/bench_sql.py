"""Memory and time of reading and diagnosing a year of 10-s data from a database (SQLite,
the embedded default), against the same record read from Parquet in the same run.

The year of the mill (8,880 h: 3,196,800 rows, `bench_memory.record`, cached in .cache/)
is written once into an SQLite file in the wide layout (a column per tag, time in hours)
and, with ``--long``, in the long layout (a row per time, tag and value: 9 × the rows).
Each step runs in a fresh process under ``/usr/bin/time -v``: peak resident memory and
wall time, with the ratio to the Parquet path. Targets: ≤ 1.5 GB, ≤ 1.5 × Parquet's time.

    .venv/bin/python benchmarks/bench_sql.py               # read + diagnose, wide (minutes)
    .venv/bin/python benchmarks/bench_sql.py --read-only   # only reading
    .venv/bin/python benchmarks/bench_sql.py --long --hours 888   # the long layout too
"""

from __future__ import annotations

import argparse
import sqlite3
import sys
from pathlib import Path

import pyarrow.parquet as pq

from bench_memory import CACHE, MPMKIT, measured, record

TARGET_MB, TARGET_RATIO = 1536, 1.5
READ_FILE = "import sys, mpmkit; print(mpmkit.read_record(sys.argv[1]).n_samples)"
READ_SQL = (
    "import sys; from mpmkit.data import SqlSource, read_sql; from mpmkit.models import mill; "
    "print(read_sql(SqlSource(sys.argv[1], table=sys.argv[2], layout=sys.argv[3]), "
    "mill()).n_samples)"
)


def database(parquet: Path, long: bool) -> Path:
    """The record's rows in an SQLite file (tables ``wide`` and, with ``long``, ``long``)."""
    path = parquet.with_suffix(".db")
    with sqlite3.connect(path) as con:
        have = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "wide" not in have or (long and "long" not in have):
            pf = pq.ParquetFile(parquet)
            names = pf.schema_arrow.names
            for n, batch in enumerate(pf.iter_batches(batch_size=200_000)):
                df = batch.to_pandas()
                if "wide" not in have:
                    df.to_sql("wide", con, index=False, if_exists="append" if n else "fail")
                if long and "long" not in have:
                    melted = df.melt(id_vars="time", value_vars=names[1:], var_name="tag")
                    melted.to_sql("long", con, index=False, if_exists="append")
                print(f"  wrote rows to {n * 200_000 + len(df):,}", end="\r", flush=True)
            if long and "long" not in have:
                con.execute("CREATE INDEX long_time ON long (time)")
            if "wide" not in have:
                con.execute("CREATE INDEX wide_time ON wide (time)")
            print()
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=8880.0, help="record length, h (a year)")
    ap.add_argument("--read-only", action="store_true", help="measure reading only")
    ap.add_argument("--long", action="store_true", help="the long layout as well")
    args = ap.parse_args()
    parquet = record(args.hours)
    db = database(parquet, args.long)
    url = f"sqlite:///{db}"
    runs = [("read", "parquet", [sys.executable, "-c", READ_FILE, str(parquet)])]
    runs.append(("read", "sqlite wide", [sys.executable, "-c", READ_SQL, url, "wide", "wide"]))
    if args.long:
        runs.append(("read", "sqlite long", [sys.executable, "-c", READ_SQL, url, "long", "long"]))
    if not args.read_only:
        strict = ["--tolerance", "strict"]
        runs.append(("diagnose", "parquet", [*MPMKIT, "diagnose", str(parquet), *strict]))
        runs.append(("diagnose", "sqlite wide", [*MPMKIT, "diagnose", "--source", url,
                     "--table", "wide", "--model", "mill", *strict]))  # fmt: skip
    print(f"{args.hours:g} h of 10-s data: {round(args.hours * 360):,} rows")
    print(f"{'step':<10}{'source':<14}{'peak RSS [MB]':>15}{'wall [s]':>10}{'× Parquet':>24}")
    base: dict[str, tuple[float, float]] = {}
    for step, source, cmd in runs:
        rss, wall = measured(cmd)
        if source == "parquet":
            base[step] = (rss, wall)
            ratio = ""
        else:
            r0, w0 = base[step]
            ok = rss <= TARGET_MB and wall <= TARGET_RATIO * w0
            ratio = f"  RSS {rss / r0:.2f}×, time {wall / w0:.2f}× {'ok' if ok else 'MISS'}"
        print(f"{step:<10}{source:<14}{rss:>15.0f}{wall:>10.1f}{ratio:>24}", flush=True)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    CACHE.mkdir(exist_ok=True)
    main()
