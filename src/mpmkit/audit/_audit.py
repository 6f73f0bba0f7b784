"""The site-wide audit: every controller of a site file diagnosed (on a local pool or a
Dask cluster, as campaigns run), each one's report and result saved as it ends, and one
dashboard ranking the controllers and their sub-models by what their mismatch costs.

A rerun of the same site file redoes only the controllers whose entry, question or data
file changed, or that failed (`Controller.key`); the others' saved results are read back.
"""

from __future__ import annotations

import json
import math
import sys
import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from mpmkit.audit._site import Controller, Site, load_site
from mpmkit.campaign import connect_scheduler, run_tasks
from mpmkit.data import Record
from mpmkit.errors import MpmkitError, SettingsError
from mpmkit.files import write_text_atomic
from mpmkit.models import convert_time

__all__ = [
    "AuditResult",
    "audit_controller",
    "main_progress",
    "ranked",
    "run_audit",
    "slice_last",
]

#: Folders of the audit's output: each controller's report and result.
REPORTS, RESULTS = "reports", "results"


def slice_last(record: Record, hours: float | None) -> Record:
    """The record's last ``hours`` (None: all of it), segments cut to match.

    Returns
    -------
    Record
        The samples at or after the record's end minus ``hours``.

    Examples
    --------
    >>> import mpmkit
    >>> rec = mpmkit.simulate(mpmkit.models.wood_berry(), "none", "step", hours=5)
    >>> slice_last(rec, 2.0).n_samples, rec.n_samples
    (121, 300)
    """
    if hours is None:
        return record
    span = convert_time(hours, "h", record.model.time_unit)
    k = int(np.searchsorted(record.time, record.time[-1] - span - 1e-9 * max(1.0, span)))
    if k == 0:
        return record
    starts = sorted({0, *(s - k for s in record.segments if s > k)})
    r = None if record.r is None else record.r[k:]
    return replace(record, time=record.time[k:], u=record.u[k:], y=record.y[k:], r=r,
                   segments=tuple(starts))  # fmt: skip


@dataclass(frozen=True)
class _Task:
    """One controller's work, as a worker receives it."""

    controller: Controller
    question: dict
    out: str
    key: str


def _read(c: Controller, spec) -> tuple[Record, list[str]]:
    from mpmkit.cases import parse_columns, read_data
    from mpmkit.data import SqlSource

    options = {
        "model": spec.model,
        "columns": parse_columns([f"{t}={n}" for t, n in c.columns.items()]),
        "default_columns": spec.columns,
        "time_column": c.time_column,
        "time_unit": c.time_unit,
        "missing": c.missing,
    }
    if c.source is not None:
        data = SqlSource(c.source, c.table, c.query, c.layout, c.tag_column, c.value_column)
    else:
        data = c.data
    return read_data(data, spec, options)


def _summary(c: Controller, diag, started: float, notes: int) -> dict:
    ctl = diag.control
    row: dict = {"controller": c.name, "model": diag.record.model.name, "error": None}
    m = diag.record.model
    row["samples"] = diag.record.n_samples
    row["hours"] = convert_time(diag.record.n_samples * m.sample_time, m.time_unit, "h")
    pmr = diag.pmr.to_dict()["channels"]
    row["decided"] = {w: sum(ch["mismatch"] == w for ch in pmr) for w in
                      ("yes", "no", "inconclusive")}  # fmt: skip
    row["warnings"] = notes
    row["seconds"] = round(time.perf_counter() - started, 3)
    if ctl is None:
        row.update(cost_increase=None, interval=None, verdict=None)
        row["channels"] = [{"channel": f"{ch['output']}/{ch['input']}", "mismatch":
                            ch["mismatch"]} for ch in pmr]  # fmt: skip
        return row
    imp = ctl.impact
    row.update(cost_increase=_num(imp.cost_increase), interval=[_num(v) for v in imp.interval])
    row["verdict"], row["threshold"] = imp.verdict, imp.threshold
    words = {(ch["output"], ch["input"]): ch["mismatch"] for ch in pmr}
    best = imp.ranking()  # the diagnosis's own order: what correcting recovers most
    row["first"] = None if not best else {"channel": f"{best[0].output}/{best[0].input}",
                                          "recovery": _num(best[0].recovery)}  # fmt: skip
    row["channels"] = [
        {"channel": f"{ch.output}/{ch.input}", "relevance": ch.verdict,
         "cost_increase": _num(ch.cost_increase), "interval": [_num(v) for v in ch.interval],
         "recovery": _num(ch.recovery), "mismatch": words.get((ch.output, ch.input))}
        for ch in sorted(imp.channels, key=lambda ch: -_order(ch.cost_increase))
    ]  # fmt: skip
    return row


def _order(v: float) -> float:
    """A cost for sorting: +∞ (an unstable fitted plant) first, no number last."""
    return v if v is not None and not math.isnan(v) else -math.inf


def _num(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def audit_controller(task: _Task) -> dict:
    """Diagnose one controller, write its report and result; never raises (a failure is
    the row's ``error``: one controller's bad data must not stop a site's audit).

    Returns
    -------
    dict
        The dashboard's row: whole-plant cost rise, interval and word, each channel's,
        the decided counts, or ``error``.

    Examples
    --------
    >>> t = _Task(Controller("x", "mill", data="no-such.csv"), {}, ".", "k")
    >>> audit_controller(t)["error"]
    'no-such.csv: no such file'
    """
    from mpmkit.cases import model_spec
    from mpmkit.diagnosis import Question
    from mpmkit.report import diagnose_record, diagnosis_html

    c, q, out = task.controller, task.question, Path(task.out)
    started = time.perf_counter()
    try:
        spec = model_spec(c.model)
        record, notes = _read(c, spec)
        record = slice_last(record, q.get("last_hours"))
        question = Question(q.get("tolerance", "control"), q.get("performance_loss"))
        diag = diagnose_record(record, "pmr", question=question)
        diag.warnings[:0] = [w for w in notes if w not in diag.all_warnings()]
        name = str(c.data) if c.source is None else f"{c.source} {c.table or 'query'}"
        page = diagnosis_html(diag, name, {"controller": c.name, **q})
        write_text_atomic(out / REPORTS / f"{c.name}.html", page, True)
        row = _summary(c, diag, started, len(diag.all_warnings()))
    except MpmkitError as exc:
        row = {"controller": c.name, "model": c.model, "error": str(exc)}
    except Exception as exc:  # a bug: the row says so, the others run on
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        row = {"controller": c.name, "model": c.model, "error": f"internal error: {tb}"}
    row["key"] = task.key
    write_text_atomic(out / RESULTS / f"{c.name}.json", json.dumps(row, indent=2) + "\n", True)
    return row


@dataclass(frozen=True)
class AuditResult:
    """What `run_audit` did: every controller's row (most costly first, failures last),
    how many were run now and how many read back, and the dashboard's path."""

    site: Site
    rows: list[dict]
    ran: int
    reused: int
    dashboard: Path
    seconds: float

    def as_text(self) -> str:
        """The ranking as a table (most costly controller first)."""
        from mpmkit.audit._dashboard import audit_summary

        return audit_summary(self).as_text(width=140)


def _saved(out: Path, c: Controller, key: str) -> dict | None:
    path = out / RESULTS / f"{c.name}.json"
    if not path.exists():
        return None
    try:
        row = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    ok = row.get("key") == key and row.get("error") is None
    return row if ok and (out / REPORTS / f"{c.name}.html").exists() else None


def _read_back(tasks: list[_Task], out: Path, force: bool) -> tuple[dict, list[_Task]]:
    """The saved rows of the controllers that need no new diagnosis (by name), and the
    tasks of those that do (all of them with ``force``)."""
    rows: dict[str, dict] = {}
    todo = []
    for t in tasks:
        saved = None if force else _saved(out, t.controller, t.key)
        if saved is not None:
            rows[t.controller.name] = saved
        else:
            todo.append(t)
    return rows, todo


def ranked(rows: list[dict]) -> list[dict]:
    """Most costly first (an unstable fitted plant, cost +∞, on top); no cost next, by
    name; failures last."""

    def order(r: dict):
        if r.get("error"):
            return (2, 0.0, r["controller"])
        cost = r.get("cost_increase")
        if cost is None:
            return (1, 0.0, r["controller"])
        return (0, -cost, r["controller"])

    return sorted(rows, key=order)


def run_audit(
    site: str | Path | Site,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler=None,
    force: bool = False,
    progress=None,
) -> AuditResult:
    """Diagnose every controller of ``site`` into ``out`` and write its dashboard.

    Parameters
    ----------
    site : path or Site
        The site file (`load_site`).
    out : path
        Folder: ``dashboard.html``, ``reports/NAME.html``, ``results/NAME.json``.
    workers, scheduler
        Local process pool size (default: all cores), or a Dask scheduler's address (or
        a ``distributed.Client``), as campaigns take them.
    force : bool
        Diagnose every controller again, even those saved with the same key.
    progress : callable, optional
        Called as ``progress(done, total, row)`` as each controller ends.

    Returns
    -------
    AuditResult
        The rows, ranked, and the dashboard's path.

    Examples
    --------
    >>> run_audit("no-such-site.toml", "audit-out")
    Traceback (most recent call last):
    mpmkit.errors.SettingsError: no-such-site.toml: no such file
    """
    site = site if isinstance(site, Site) else load_site(site)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SettingsError(f"{out}: a file; the audit writes a folder", parameter="out")
    q = site.question()
    tasks = [_Task(c, q, str(out.resolve()), c.key(q)) for c in site.controllers]
    rows, todo = _read_back(tasks, out, force)
    client, owned = connect_scheduler(scheduler)
    started = time.perf_counter()
    try:
        (out / REPORTS).mkdir(parents=True, exist_ok=True)
        (out / RESULTS).mkdir(parents=True, exist_ok=True)

        def finish(task: _Task, row: dict) -> None:
            rows[task.controller.name] = row
            if progress is not None:
                progress(len(rows), len(tasks), row)

        def lost(task: _Task, exc: BaseException) -> None:
            c = task.controller
            rows[c.name] = {"controller": c.name, "model": c.model, "error": f"lost: {exc}"}

        key = lambda t: f"audit-{t.controller.name}-{t.key}"  # noqa: E731
        run_tasks(todo, audit_controller, finish, lost, workers, client, key)
    finally:
        if owned:
            client.close()
    from mpmkit.audit._dashboard import dashboard_html

    order = ranked([rows[c.name] for c in site.controllers])
    seconds = time.perf_counter() - started
    result = AuditResult(site, order, len(todo), len(tasks) - len(todo), out / "dashboard.html",
                         seconds)  # fmt: skip
    write_text_atomic(result.dashboard, dashboard_html(result), True)
    return result


def main_progress(done: int, total: int, row: dict) -> None:
    """A line per finished controller on standard error."""
    what = row.get("error") or (
        f"cost {100 * row['cost_increase']:+.1f} % ({row['verdict']})"
        if row.get("cost_increase") is not None else "done"
    )  # fmt: skip
    print(f"[{done}/{total}] {row['controller']}: {what}", file=sys.stderr, flush=True)
