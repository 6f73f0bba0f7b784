"""Start-up and end-to-end wall time of the commands an engineer runs all day.

Run:  .venv/bin/python benchmarks/bench_startup.py [--repeat R] [--hours H]

Times whole processes (as a shell starts them): ``python -c pass`` (the baseline, in the
same run), ``python -c "import mpmkit"``, ``mpmkit --help``, ``mpmkit model show mill`` and
``mpmkit tolerances`` (computed afresh), ``mpmkit diagnose`` (the control answer: bands
read from the cache, impacts computed) and ``--tolerance strict`` on H hours (default 24)
of noisy mill data, written first by
``mpmkit simulate`` (the paper's scenario and dither, PSE = JT = 0.0005, SLEV = 0.05, seed
11). Each is run once to warm the file cache, then R times (default 5), interleaved with
the baseline; prints the median, min and max wall seconds, the median's ratio to the
baseline, and the targets (``--help``, ``model show`` ≤ 0.5 s, ``tolerances`` ≤ 10 s,
``diagnose`` ≤ 3 s, on an idle machine). Quote it from an idle machine: a busy core
doubles these figures.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent
NOISE = "PSE=0.0005,JT=0.0005,SLEV=0.05"
#: Command label → wall-time target in seconds (None: reported only).
TARGETS = {
    "import mpmkit": None,
    "--help": 0.5,
    "model show mill": 0.5,
    "tolerances --model mill (no cache)": 10.0,
    "diagnose": 3.0,
    "diagnose --tolerance strict": None,
}


def _mpmkit() -> str:
    exe = BIN / "mpmkit"
    found = exe if exe.exists() else shutil.which("mpmkit")
    if found is None:
        sys.exit("bench_startup: no mpmkit command beside this Python (run `make` first)")
    return str(found)


def wall(cmd: list[str], cwd: Path) -> float:
    """Wall seconds of one run of ``cmd``, which must succeed."""
    t0 = time.perf_counter()
    run = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if run.returncode != 0:
        sys.exit(f"bench_startup: {' '.join(cmd)} failed:\n{run.stderr[-2000:]}")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="counted runs (default 5)")
    ap.add_argument("--hours", type=float, default=24.0, help="diagnosed record (default 24)")
    args = ap.parse_args()
    exe = _mpmkit()
    with tempfile.TemporaryDirectory(prefix="mpmkit-bench-") as tmp:
        cwd = Path(tmp)
        data = cwd / "mill.parquet"
        wall([exe, "simulate", "--hours", f"{args.hours:g}", "--seed", "11", "--noise",
              NOISE, "--out", str(data)], cwd)  # fmt: skip
        commands = {
            "python -c pass": [sys.executable, "-c", "pass"],
            "import mpmkit": [sys.executable, "-c", "import mpmkit"],
            "--help": [exe, "--help"],
            "model show mill": [exe, "model", "show", "mill"],
            "tolerances --model mill (no cache)": [exe, "tolerances", "--no-cache"],
            "diagnose": [exe, "diagnose", str(data)],
            "diagnose --tolerance strict": [exe, "diagnose", str(data), "--tolerance", "strict"],
        }
        times: dict[str, list[float]] = {k: [] for k in commands}
        for cmd in commands.values():
            wall(cmd, cwd)  # warm-up: file cache, numba's and Python's byte-code caches
        for _ in range(args.repeat):
            for label, cmd in commands.items():  # interleaved: drift hits all alike
                times[label].append(wall(cmd, cwd))
    base = statistics.median(times["python -c pass"])
    print(f"{'command':34} {'median s':>9} {'min s':>7} {'max s':>7} {'× pass':>8}  target")
    for label, ts in times.items():
        med = statistics.median(ts)
        target = TARGETS.get(label)
        verdict = (
            "" if target is None else f"≤ {target:g} s: {'met' if med <= target else 'NOT met'}"
        )
        name = label if label.startswith(("python", "import")) else f"mpmkit {label}"
        if label.startswith("diagnose"):
            name = f"mpmkit {label} ({args.hours:g} h)"
        print(f"{name:34} {med:9.3f} {min(ts):7.3f} {max(ts):7.3f} {med / base:8.1f}  {verdict}")
    print(f"{args.repeat} runs each, interleaved, after one warm-up; baseline python -c pass")


if __name__ == "__main__":
    main()
