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

import multiprocessing
import os
import re
import signal
import sys
import threading
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from mpmkit.campaign._draw import CaseSpec, draw_case
from mpmkit.campaign._run import case_key, run_case
from mpmkit.campaign._settings import EXCITATIONS, CampaignSettings, check_campaign
from mpmkit.campaign._store import (
    _claim,
    _has_rows,
    _merge,
    _parts_dir,
    _write_part,
    read_campaign,
    signature,
)
from mpmkit.errors import MpmkitError, SettingsError
from mpmkit.files import shown

#: Seconds a Dask scheduler has to answer before the campaign is refused.
SCHEDULER_TIMEOUT = 10.0
#: How often a case lost to a dead worker is tried again.
_RETRIES = 2

__all__ = [
    "CampaignIncomplete",
    "CampaignInterrupted",
    "connect_scheduler",
    "plan",
    "run_campaign",
    "run_tasks",
]


def plan(settings: CampaignSettings) -> list[CaseSpec]:
    """The campaign's cases, every setting checked first (before any case runs).

    Returns
    -------
    list of CaseSpec
        Case k for k in ``range(settings.n_cases)`` (`draw_case`).

    Examples
    --------
    >>> cases = plan(CampaignSettings(3, seed=1, hours=(6.0, 12.0)))
    >>> [(c.case, c.hours) for c in cases]
    [(0, 6.0), (1, 12.0), (2, 6.0)]
    """
    check_campaign(settings)
    if settings.excitation not in EXCITATIONS:
        raise SettingsError(
            f"excitation={settings.excitation!r}: one of {', '.join(EXCITATIONS)}",
            parameter="excitation",
        )
    return [draw_case(k, settings) for k in range(settings.n_cases)]


class CampaignInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) stopped a campaign; the finished cases are saved.

    Examples
    --------
    >>> issubclass(CampaignInterrupted, KeyboardInterrupt)
    True
    """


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


def run_tasks(todo: list, task, finish, lost, workers: int | None = None, client=None,
              key=None) -> None:  # fmt: skip
    """Run ``task(item)`` for every item of ``todo`` on a local pool of ``workers``
    spawned processes (default: all cores; 1: in this process) or on the Dask ``client``'s
    cluster; ``finish(item, result)`` as each ends, ``lost(item, exc)`` for an item whose
    worker died (retried first). ``task`` must never raise and be importable by name;
    ``key(item)`` names a Dask task.

    Returns
    -------
    None

    Examples
    --------
    >>> done = []
    >>> run_tasks([1, 2], abs, lambda i, r: done.append(r), print, workers=1)
    >>> done
    [1, 2]
    """
    if client is not None:
        _run_on_dask(todo, 0, client, finish, lost, task, key or str)
    else:
        _run_locally(todo, workers or os.cpu_count() or 1, finish, lost, task)


def connect_scheduler(scheduler):
    """A Dask client for a scheduler address (or a Client used as it is) and whether the
    caller owns it (and closes it); a refused or silent scheduler is a `SettingsError`.

    Returns
    -------
    tuple
        ``(client or None, owned)``.

    Examples
    --------
    >>> connect_scheduler(None)
    (None, False)
    """
    return _connect(scheduler)


def _run_on_dask(todo: list, seed: int, client, finish, lost, task=None, key=None) -> None:
    from distributed import as_completed as dask_completed

    task, key = task or run_case, key or case_key
    futures = {
        client.submit(task, s, pure=False, retries=_RETRIES, key=f"mpmkit-{seed}-{key(s)}"): s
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


def _run_locally(todo: list, n: int, finish, lost, task=None) -> None:
    task = task or run_case
    if n == 1:
        for spec in todo:
            finish(spec, task(spec))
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
            futures = {pool.submit(task, s): s for s in todo}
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
        todo = [s for s in todo if s in broken]  # in the order given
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
    settings: CampaignSettings,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | object | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    force: bool = False,
) -> pd.DataFrame:
    """Run (or resume) the campaign ``settings`` and return every row of ``out``.

    Parameters
    ----------
    settings : CampaignSettings
        The cases: how many, their seed, run lengths, noise, draw and excitation.
    out : path
        Parquet file of results (one row per case × method).
    workers, scheduler
        Local process pool size (default: all cores), or the address of a Dask scheduler
        (or a ``distributed.Client``) on whose cluster the same tasks run.
    progress, retry_failed, force
        Show a progress bar on standard error; run again the cases whose rows hold an
        error; start afresh when ``out`` holds a campaign with another signature.

    Returns
    -------
    pandas.DataFrame
        Every row of ``out``, sorted by case, hours, noise and method.

    Raises
    ------
    SettingsError
        A bad setting, or ``out`` holding another campaign (before any case runs).
    CampaignInterrupted
        On Ctrl-C / SIGTERM, after the workers are stopped; finished cases are kept.

    Examples
    --------
    >>> run_campaign(CampaignSettings(2, seed=1, hours=(0.0,)), "c.parquet")
    ... # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    mpmkit.errors.SettingsError: hours=[0.0]: run lengths must be finite, > 0 and at most ...
    """
    out = _checked_out(out, workers)
    specs = plan(settings)
    sig = signature(settings)
    client, owned = _connect(scheduler)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        _claim(out, sig, force)
        todo = _not_done(specs, out, retry_failed)
        _execute(todo, len(specs), out, settings.seed, client, workers, progress)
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
    """Some cases could not run because workers died; the finished ones are saved.

    Examples
    --------
    >>> issubclass(CampaignIncomplete, MpmkitError), issubclass(CampaignIncomplete, RuntimeError)
    (True, True)
    """


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt
