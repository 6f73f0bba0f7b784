"""Monte Carlo campaigns: many cases, a local process pool or a Dask cluster, resumable.

Every finished case is written at once as its own small Parquet part next to the output
(``FILE.parquet.parts/``, written to a temporary name and renamed, so a part is whole or
absent); at the end the parts are merged into ``FILE.parquet``. A rerun with the same
arguments reads both, skips the cases already there and merges again: an interrupted run
loses nothing it had finished.

A campaign file carries its signature (seed, run lengths, noise, null share: everything
that changes a case's result); a rerun with other arguments against it is refused. A case
that raises is recorded with its error (rerun with ``retry_failed``); a case lost to the
infrastructure (a killed worker, a lost Dask worker) is retried and, if it still cannot
run, left out of the file, never recorded as a result.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import multiprocessing
import os
import re
import shutil
import signal
import sys
import threading
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from mpmkit.campaign._draw import GENERIC_SPREAD, CaseSpec, draw_case
from mpmkit.campaign._run import case_key, run_case
from mpmkit.errors import DataError, MpmkitError, SettingsError
from mpmkit.files import shown, write_atomic, write_text_atomic
from mpmkit.models import ProcessModel, mill, model_to_dict
from mpmkit.simulation import check_seed, plant_model

#: Seconds a Dask scheduler has to answer before the campaign is refused.
SCHEDULER_TIMEOUT = 10.0
#: How often a case lost to a dead worker is tried again.
_RETRIES = 2
#: Set-point excitations of a campaign's PMR runs.
EXCITATIONS = ("dither", "prbs")

#: Version of the verdict rules a campaign's rows are judged by (bumped when a rule
#: changes what a case's rows say: partial correlation against a closed-loop null).
RULES = "2026-12-15"
#: Parquet metadata key of a merged campaign file's signature.
_SIGNATURE_KEY = b"mpmkit-campaign"

__all__ = [
    "CampaignIncomplete",
    "CampaignInterrupted",
    "campaign_summary",
    "check_campaign",
    "plan",
    "read_campaign",
    "run_campaign",
    "signature",
]


def plan(
    n_cases: int,
    seed: int,
    hours: Sequence[float],
    noise: dict[str, float] | None,
    null_share: float = 0.2,
    plant: str | None = None,
    excitation: str = "dither",
    model: ProcessModel | None = None,
    spread: float = GENERIC_SPREAD,
) -> list[CaseSpec]:
    """The campaign's cases: case k draws its scenario from (seed, k) and its length from
    ``hours`` in turn. Every argument is checked here, before any case runs."""
    check_campaign(n_cases, seed, hours, noise, null_share, plant, model, spread)
    if excitation not in EXCITATIONS:
        raise SettingsError(
            f"excitation={excitation!r}: one of {', '.join(EXCITATIONS)}", parameter="excitation"
        )
    return [
        draw_case(k, seed, hours[k % len(hours)], noise, null_share, plant=plant,
                  excitation=excitation, model=model, spread=spread)
        for k in range(n_cases)
    ]  # fmt: skip


def check_campaign(
    n_cases: int,
    seed: int,
    hours: Sequence[float],
    noise: dict[str, float] | None,
    null_share: float,
    plant: str | None = None,
    model: ProcessModel | None = None,
    spread: float = GENERIC_SPREAD,
) -> None:
    """`SettingsError` naming the first bad argument of a campaign."""
    if isinstance(n_cases, bool) or not isinstance(n_cases, int) or not 1 <= n_cases <= 10**6:
        raise SettingsError(
            f"n_cases={n_cases!r}: need a whole number of cases from 1 to 1,000,000",
            parameter="n_cases",
        )
    check_seed(seed)
    if not hours or any(not (math.isfinite(h) and 0 < h <= 24 * 365) for h in hours):
        raise SettingsError(
            f"hours={list(hours)}: run lengths must be finite, > 0 and at most a year (8760 h)",
            parameter="hours",
        )
    if model is not None and plant is not None:
        raise SettingsError(
            f"model={model.name!r} with plant={plant!r}: a nonlinear plant's campaign runs "
            "under its own model; give one or the other",
            parameter="model",
        )
    if not (math.isfinite(spread) and 0 < spread <= 0.5):
        raise SettingsError(
            f"spread={spread!r}: the relative size of drawn changes, above 0 and at most 0.5",
            parameter="spread",
        )
    if model is None:
        model = mill() if plant is None else plant_model(plant)
    for cv, sigma in (noise or {}).items():
        if cv not in model.output_names:
            raise SettingsError(
                f"noise {cv}={sigma}: {cv!r} is not a CV of {model.name} "
                f"({', '.join(model.output_names)})",
                parameter="noise",
            )
        if not (math.isfinite(sigma) and sigma >= 0):
            raise SettingsError(
                f"noise {cv}={sigma}: σ must be finite and >= 0", parameter="noise"
            )
    if not (math.isfinite(null_share) and 0 <= null_share <= 1):
        raise SettingsError(
            f"null_share={null_share}: a share from 0 to 1", parameter="null_share"
        )


def signature(
    seed: int,
    hours: Sequence[float],
    noise: dict[str, float] | None,
    null_share: float,
    plant: str | None = None,
    excitation: str = "dither",
    model: ProcessModel | None = None,
    spread: float = GENERIC_SPREAD,
) -> dict:
    """What makes the cases of a campaign what they are (its cache key beyond the case):
    for a campaign over a model file, the model itself (a digest of every number in it,
    its tuning included) and the spread of the drawn changes."""
    sig = {
        "seed": int(seed),
        "hours": [float(h) for h in hours],
        "noise": {k: float(v) for k, v in sorted((noise or {}).items())},
        "null_share": float(null_share),
        "draw": "craig-macleod-v1" if plant is None else "physical-v1",
        # the verdict rules the rows were judged by: a rule change is another campaign
        "rules": RULES,
    }
    if model is not None:
        sig["draw"] = "generic-v1"
        sig["model"] = model.name
        sig["model_digest"] = model_digest(model)
        sig["spread"] = float(spread)
    if plant is not None:
        sig["plant"] = plant
    if excitation != "dither":
        sig["excitation"] = excitation
    return sig


def model_digest(model: ProcessModel) -> str:
    """SHA-256 of the model's every number and name (its experiments' tuning included)."""
    d = model_to_dict(model)
    if model.experiment is not None:
        d["experiment"] = dataclasses.asdict(model.experiment)
    text = json.dumps(d, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _signature_text(sig: dict) -> str:
    noise = ",".join(f"{k}={v!r}" for k, v in sig["noise"].items()) or "none"
    hours = ",".join(repr(h) for h in sig["hours"])
    text = f"seed {sig['seed']}, hours {hours}, noise {noise}, null share {sig['null_share']!r}"
    text += f", plant {sig['plant']}" if sig.get("plant") else ""
    if sig.get("model"):
        text += f", model {sig['model']} ({sig['model_digest'][:12]}), spread {sig['spread']!r}"
    text += f", excitation {sig.get('excitation', 'dither')}"
    return text + f", rules of {sig.get('rules', 'before 2026-12-15')}"


def _stored_signature(out: Path) -> dict | None:
    meta_file = _parts_dir(out) / "campaign.json"
    if meta_file.exists():
        try:
            sig = json.loads(meta_file.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError, UnicodeDecodeError):
            raise DataError(f"{meta_file}: unreadable campaign signature") from None
        if not isinstance(sig, dict) or not {"seed", "hours", "noise", "null_share"} <= set(sig):
            raise DataError(f"{meta_file}: not a campaign signature")
        return sig
    if out.exists():
        try:
            raw = (pq.read_schema(out).metadata or {}).get(_SIGNATURE_KEY)
        except (pa.ArrowInvalid, OSError) as exc:
            raise DataError(f"{out}: not a campaign file ({exc})") from None
        if raw is None:
            return None
        try:
            sig = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise DataError(f"{out}: its campaign signature is not valid JSON") from None
        if not isinstance(sig, dict) or not {"seed", "hours", "noise", "null_share"} <= set(sig):
            raise DataError(f"{out}: its campaign signature is not a campaign's")
        return sig
    return None


def _claim(out: Path, sig: dict, force: bool) -> None:
    """Refuse to mix two campaigns in ``out``; record ``sig`` as its signature."""
    stored = _stored_signature(out)
    if stored is not None and stored != sig and not force:
        raise SettingsError(
            f"{out} holds another campaign ({_signature_text(stored)}); this run asks "
            f"{_signature_text(sig)}. Use another --out, or --force to start it afresh",
            parameter="out",
        )
    if out.exists() and stored is None:
        try:
            cols = set(pq.read_schema(out).names)
        except (pa.ArrowInvalid, OSError) as exc:
            raise DataError(f"{out}: not a campaign file ({exc})") from None
        if not {"key", "method"} <= cols:
            raise SettingsError(
                f"{out} exists and is not a campaign file; use another --out (--force "
                "overwrites campaign files only)",
                parameter="out",
            )
    if force and stored != sig:
        out.unlink(missing_ok=True)
        shutil.rmtree(_parts_dir(out), ignore_errors=True)
    parts = _parts_dir(out)
    parts.mkdir(parents=True, exist_ok=True)
    write_text_atomic(parts / "campaign.json", json.dumps(sig))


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
    if not {"key", "method"} <= set(df.columns):
        raise DataError(
            f"{out}: not a campaign file (no 'key' and 'method' columns); campaign files "
            "are written by mpmkit campaign --out"
        )
    return df.drop_duplicates(subset=["key", "method"], keep="last").reset_index(drop=True)


def _write_part(out: Path, rows: list[dict]) -> None:
    parts = _parts_dir(out)
    parts.mkdir(parents=True, exist_ok=True)
    name = rows[0]["key"].replace("|", "_").replace("=", "-").replace(",", "+").replace("/", "-")
    write_atomic(parts / f"{name}.parquet", pd.DataFrame(rows).to_parquet)


def _merge(out: Path, sig: dict | None = None) -> pd.DataFrame:
    df = read_campaign(out)
    if df.empty:
        return df
    df = df.sort_values(["case", "hours", "noise", "method"]).reset_index(drop=True)
    table = pa.Table.from_pandas(df, preserve_index=False)
    if sig is not None:
        meta = {**(table.schema.metadata or {}), _SIGNATURE_KEY: json.dumps(sig).encode()}
        table = table.replace_schema_metadata(meta)
    write_atomic(out, lambda tmp: pq.write_table(table, tmp))
    parts = _parts_dir(out)
    if parts.exists():
        for p in parts.glob("*.parquet"):
            p.unlink()
        (parts / "campaign.json").unlink(missing_ok=True)
        try:
            parts.rmdir()
        except OSError:
            pass
    return df


class CampaignInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) stopped a campaign; the finished cases are saved."""


def _die_with_parent(parent: int) -> None:  # pragma: no cover - runs in the workers
    """Worker initialiser: on Linux, the kernel sends SIGTERM when the parent dies; a
    worker whose parent died while it was starting (a spawned worker imports for a second
    or more first) stops at once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's handler: just stop
    # tqdm's default lock is a multiprocessing semaphore made on first use; a worker
    # stopped by SIGTERM never releases it, and multiprocessing reports it leaked at exit
    tqdm.set_lock(threading.RLock())
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except OSError:
            pass
    if os.getppid() != parent:
        os._exit(0)


def _connect(scheduler):
    """A Dask client for ``scheduler`` (an address, or a Client used as it is) and whether
    this run owns it; checked before the campaign claims its output, so a refused
    scheduler leaves no file behind."""
    if scheduler is None or not isinstance(scheduler, str):
        return scheduler, False
    if not re.match(r"^(tcp|tls|ws|wss|inproc|ucx)://[^/:]+:\d+$", scheduler):
        raise SettingsError(
            f"scheduler={shown(scheduler)!r}: expected a Dask scheduler address such as "
            "tcp://10.0.0.5:8786",
            parameter="scheduler",
        )
    from distributed import Client

    try:
        _probe(scheduler, SCHEDULER_TIMEOUT)
        return Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT:g}s"), True
    except (OSError, TimeoutError) as exc:
        raise SettingsError(
            f"cannot reach the Dask scheduler at {scheduler} within {SCHEDULER_TIMEOUT:g} s "
            + (f"({exc})" if str(exc) else "(it took the connection but never answered)"),
            parameter="scheduler",
        ) from None
    except TypeError as exc:  # e.g. tls:// without Dask's TLS settings configured
        raise SettingsError(
            f"cannot connect to the Dask scheduler at {scheduler}: {exc}",
            parameter="scheduler",
        ) from None
    except Exception as exc:  # something answered, but not Dask's protocol (an HTTP server)
        raise SettingsError(
            f"the server at {scheduler} answered, but not as a Dask scheduler "
            f"({type(exc).__name__}); check the address and port",
            parameter="scheduler",
        ) from None


def _probe(address: str, seconds: float) -> None:
    """Open and close one connection to ``address`` with Dask's handshake (and its TLS
    settings from Dask's configuration), within ``seconds`` in all: `distributed.Client`
    waits forever on a server that accepts the connection and never answers. Run on a
    thread of its own, so a caller inside an event loop (a notebook) is no obstacle."""
    import asyncio

    from distributed.comm import connect
    from distributed.security import Security

    said: list[BaseException] = []

    async def probe() -> None:
        args = Security().get_connection_args("client")
        comm = await asyncio.wait_for(connect(address, timeout=seconds, **args), seconds)
        await comm.close()

    def run() -> None:
        try:
            asyncio.run(probe())
        except BaseException as exc:  # handed to the caller's thread
            said.append(exc)

    thread = threading.Thread(target=run, name="mpmkit-scheduler-probe", daemon=True)
    thread.start()
    thread.join(seconds + 5.0)
    if thread.is_alive():
        raise TimeoutError
    if said:
        raise said[0]


def _run_on_dask(todo: list[CaseSpec], seed: int, client, finish, lost) -> None:
    from distributed import as_completed as dask_completed

    futures = {
        client.submit(
            run_case, s, pure=False, retries=_RETRIES, key=f"mpmkit-{seed}-{case_key(s)}"
        ): s
        for s in todo
    }
    for fut in dask_completed(futures):
        spec = futures[fut]
        try:
            rows = fut.result()
        except Exception as exc:  # run_case never raises: the worker was lost
            lost(spec, exc)
            continue
        finish(spec, rows)


def _run_locally(todo: list[CaseSpec], n: int, finish, lost) -> None:
    if n == 1:
        for spec in todo:
            finish(spec, run_case(spec))
        return
    for attempt in range(_RETRIES + 1):
        broken: list[CaseSpec] = []
        # spawned, not forked: a fork copies the locks of the parent's other threads (Arrow's
        # and the BLAS pool's) in whatever state they are in, and a worker may then wait on
        # one that no thread will release (seen: a test run whose two workers hung on one)
        pool = ProcessPoolExecutor(
            max_workers=n,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_die_with_parent,
            initargs=(os.getpid(),),
        )
        try:
            futures = {pool.submit(run_case, s): s for s in todo}
            for fut in as_completed(futures):
                spec = futures[fut]
                try:
                    rows = fut.result()
                except BrokenProcessPool:  # a worker died: the case did not run
                    broken.append(spec)
                    continue
                finish(spec, rows)
        except BaseException:
            _kill(pool)
            raise
        pool.shutdown(wait=True)
        if not broken:
            return
        todo = sorted(broken, key=lambda s: s.case)
        if attempt == _RETRIES:
            for spec in todo:
                lost(spec, RuntimeError(f"a worker process died {attempt + 1} times"))


def _kill(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: cancel what has not started and terminate the workers."""
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)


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
    retry_failed: bool = False,
    force: bool = False,
    plant: str | None = None,
    excitation: str = "dither",
    model: ProcessModel | None = None,
    spread: float = GENERIC_SPREAD,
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
    null_share : float
        Share of null cases (plant = model).
    retry_failed : bool
        Run again the cases whose rows hold an error.
    force : bool
        Start afresh when ``out`` holds a campaign with another signature.
    plant : str, optional
        A nonlinear plant (``"nonlinear-mill"``): each case is a random physical change of
        it under its model (``mill-2013``), scored against the re-linearised truth.
    excitation : {"dither", "prbs"}
        Set-point excitation of every case's PMR run (the paper's white dither, or a PRBS
        of the same amplitude held 6 samples).
    model : ProcessModel, optional
        A model other than the mill (a model file's, `ModelSpec.tuned_model`, so its
        ``[mpc]`` tunes the runs): each case is a random change of its channels
        (`draw_generic`), scored against the analytic truth. Run lengths stay in hours.
    spread : float
        Relative size of a generic model's drawn gain and time-constant changes.

    Raises
    ------
    SettingsError
        A bad argument, or ``out`` holding another campaign (before any case runs).
    CampaignInterrupted
        On Ctrl-C / SIGTERM, after the workers are stopped; finished cases are kept.
    """
    out = _checked_out(out, workers)
    specs = plan(n_cases, seed, hours, noise, null_share, plant, excitation, model, spread)
    sig = signature(seed, hours, noise, null_share, plant, excitation, model, spread)
    client, owned = _connect(scheduler)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        _claim(out, sig, force)
        todo = _not_done(specs, out, retry_failed)
        _execute(todo, len(specs), out, seed, client, workers, progress)
    finally:
        if owned:
            client.close()
    return _merge(out, sig)


def _checked_out(out: str | Path, workers: int | None) -> Path:
    """``out`` as a campaign file name, and ``workers`` checked."""
    out = Path(out)
    if out.suffix.lower() not in (".parquet", ".pq"):
        raise SettingsError(
            f"out={str(out)!r}: a campaign is written as .parquet", parameter="out"
        )
    if out.is_dir():
        raise SettingsError(f"out={str(out)!r} is a folder; name a file", parameter="out")
    if workers is not None and (isinstance(workers, bool) or not 1 <= workers <= 1024):
        raise SettingsError(f"workers={workers!r}: from 1 to 1024", parameter="workers")
    return out


def _not_done(specs: list[CaseSpec], out: Path, retry_failed: bool) -> list[CaseSpec]:
    """The cases ``out`` holds no rows of (with ``retry_failed``, also those that failed)."""
    done = read_campaign(out)
    if not done.empty and retry_failed:
        done = done.loc[~done["key"].isin(set(done.loc[done["error"].notna(), "key"]))]
    done_keys = set(done["key"]) if not done.empty else set()
    return [s for s in specs if case_key(s) not in done_keys]


def _execute(todo, n_specs: int, out: Path, seed: int, client, workers, progress) -> None:
    """Run ``todo`` (locally or on Dask) with a progress bar, each case saved as it ends;
    Ctrl-C / SIGTERM → `CampaignInterrupted`; cases the infrastructure lost →
    `CampaignIncomplete` (the parts stay unmerged, so a rerun retries just those)."""
    bar = tqdm(
        total=n_specs,
        initial=n_specs - len(todo),
        unit="case",
        desc="campaign",
        disable=not progress,
        file=sys.stderr,
    )
    lost_cases: list[str] = []

    def finish(spec: CaseSpec, rows: list[dict]) -> None:
        _write_part(out, rows)
        bar.update(1)

    def lost(spec: CaseSpec, exc: BaseException) -> None:
        lost_cases.append(f"case {spec.case} ({type(exc).__name__}: {exc})")

    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        if todo and client is not None:
            _run_on_dask(todo, seed, client, finish, lost)
        elif todo:
            _run_locally(todo, workers or os.cpu_count() or 1, finish, lost)
    except KeyboardInterrupt:
        bar.close()
        n_done = len(read_campaign(out)["key"].unique()) if _has_rows(out) else 0
        raise CampaignInterrupted(
            f"campaign interrupted: {n_done} of {n_specs} cases are saved in "
            f"{_parts_dir(out)}; rerun the same command to resume"
        ) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    bar.close()
    if lost_cases:
        raise CampaignIncomplete(
            f"{len(lost_cases)} case(s) could not run (the infrastructure failed, not the "
            f"case): {'; '.join(lost_cases[:3])}. The others are saved; rerun the same "
            "command to retry them"
        )


class CampaignIncomplete(MpmkitError, RuntimeError):
    """Some cases could not run because workers died; the finished ones are saved."""


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _has_rows(out: Path) -> bool:
    return out.exists() or any(_parts_dir(out).glob("*.parquet"))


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
