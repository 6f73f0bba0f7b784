"""Monte Carlo campaigns: many cases, a local process pool or a Dask cluster, resumable.

Every finished case is written at once as its own small Parquet part next to the output
(``FILE.parquet.parts/``, written to a temporary name and renamed, so a part is whole or
absent); at the end the parts are merged into ``FILE.parquet``. A rerun with the same
arguments reads both, skips the cases already there and merges again: an interrupted run
loses nothing it had finished.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from mpmkit.campaign._draw import CaseSpec, draw_case
from mpmkit.campaign._run import METHODS, _base, case_key, run_case
from mpmkit.errors import DataError, SettingsError

__all__ = ["campaign_summary", "plan", "read_campaign", "run_campaign"]


def plan(
    n_cases: int,
    seed: int,
    hours: Sequence[float],
    noise: dict[str, float] | None,
    null_share: float = 0.2,
) -> list[CaseSpec]:
    """The campaign's cases: case k draws its scenario from (seed, k) and its length from
    ``hours`` in turn."""
    if n_cases < 1:
        raise SettingsError(f"n_cases={n_cases}: need at least one case", parameter="n_cases")
    if not hours or any(h <= 0 for h in hours):
        raise SettingsError(f"hours={list(hours)}: lengths must be > 0", parameter="hours")
    return [draw_case(k, seed, hours[k % len(hours)], noise, null_share) for k in range(n_cases)]


def _parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


def read_campaign(out: str | Path) -> pd.DataFrame:
    """All rows written so far: the merged file plus parts of an unfinished run."""
    out = Path(out)
    frames = []
    if out.exists():
        try:
            frames.append(pd.read_parquet(out))
        except Exception as exc:
            raise DataError(f"{out}: not a campaign file: {exc}") from None
    parts = _parts_dir(out)
    if parts.exists():
        frames += [pd.read_parquet(p) for p in sorted(parts.glob("*.parquet"))]
    if not frames:
        return pd.DataFrame()
    df = pd.concat(frames, ignore_index=True)
    return df.drop_duplicates(subset=["key", "method"], keep="last").reset_index(drop=True)


def _write_part(out: Path, rows: list[dict]) -> None:
    parts = _parts_dir(out)
    parts.mkdir(parents=True, exist_ok=True)
    name = rows[0]["key"].replace("|", "_").replace("=", "-").replace(",", "+").replace("/", "-")
    tmp = parts / f".{name}.tmp"
    pd.DataFrame(rows).to_parquet(tmp)
    tmp.replace(parts / f"{name}.parquet")


def _merge(out: Path) -> pd.DataFrame:
    df = read_campaign(out)
    if df.empty:
        return df
    df = df.sort_values(["case", "hours", "noise", "method"]).reset_index(drop=True)
    tmp = out.with_name(out.name + ".tmp")
    df.to_parquet(tmp)
    tmp.replace(out)
    parts = _parts_dir(out)
    if parts.exists():
        for p in parts.glob("*.parquet"):
            p.unlink()
        try:
            parts.rmdir()
        except OSError:
            pass
    return df


def _failed(spec: CaseSpec, exc: BaseException) -> list[dict]:
    return [{**_base(spec, m), "error": f"worker: {type(exc).__name__}: {exc}"} for m in METHODS]


def _run_on_dask(todo: list[CaseSpec], seed: int, scheduler, finish) -> None:
    from distributed import Client
    from distributed import as_completed as dask_completed

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        futures = {
            client.submit(run_case, s, pure=False, key=f"mpmkit-{seed}-{case_key(s)}"): s
            for s in todo
        }
        for fut in dask_completed(futures):
            spec = futures[fut]
            try:
                rows = fut.result()
            except Exception as exc:  # a worker died or the task could not run
                rows = _failed(spec, exc)
            finish(spec, rows)
    finally:
        if client is not scheduler:
            client.close()


def _run_locally(todo: list[CaseSpec], n: int, finish) -> None:
    if n == 1:
        for spec in todo:
            finish(spec, run_case(spec))
        return
    with ProcessPoolExecutor(max_workers=n) as pool:
        futures = {pool.submit(run_case, s): s for s in todo}
        for fut in as_completed(futures):
            spec = futures[fut]
            try:
                rows = fut.result()
            except Exception as exc:
                rows = _failed(spec, exc)
            finish(spec, rows)


def run_campaign(
    n_cases: int,
    seed: int,
    out: str | Path,
    hours: Sequence[float] = (60.0,),
    noise: dict[str, float] | None = None,
    workers: int | None = None,
    scheduler: str | object | None = None,
    null_share: float = 0.2,
    progress: bool = True,
) -> pd.DataFrame:
    """Run (or resume) a campaign and return every row of ``out``.

    Parameters
    ----------
    n_cases, seed : int
        Number of cases and the campaign seed; case k is the same in every run.
    out : path
        Parquet file of results (one row per case × method).
    hours : sequence of float
        Run lengths; case k uses ``hours[k % len(hours)]``.
    noise : dict, optional
        Measurement-noise σ per CV for every case.
    workers : int, optional
        Local process pool size (default: all cores).
    scheduler : str or distributed.Client, optional
        Address of a Dask scheduler (or a Client): the same tasks run on that cluster.
    """
    out = Path(out)
    if out.suffix.lower() not in (".parquet", ".pq"):
        raise SettingsError(
            f"out={str(out)!r}: a campaign is written as .parquet", parameter="out"
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    specs = plan(n_cases, seed, hours, noise, null_share)
    done = read_campaign(out)
    done_keys = set(done["key"]) if not done.empty else set()
    todo = [s for s in specs if case_key(s) not in done_keys]
    bar = tqdm(
        total=len(specs),
        initial=len(specs) - len(todo),
        unit="case",
        desc="campaign",
        disable=not progress,
        file=sys.stderr,
    )

    def finish(spec: CaseSpec, rows: list[dict]) -> None:
        _write_part(out, rows)
        bar.update(1)

    if todo and scheduler is not None:
        _run_on_dask(todo, seed, scheduler, finish)
    elif todo:
        _run_locally(todo, workers or os.cpu_count() or 1, finish)
    bar.close()
    return _merge(out)


def campaign_summary(df: pd.DataFrame) -> str:
    """What a campaign table holds: cases, cases with errors, and the first error."""
    if df.empty:
        return "0 cases"
    failed = df.loc[df["error"].notna()]
    errors = int(failed["key"].nunique())
    text = f"{df['key'].nunique()} cases ({errors} with errors)"
    if errors:
        first = failed[["case", "method", "error"]].iloc[0]
        text += f"\nfirst error: case {first['case']} {first['method']}: {first['error']}"
    return text
