"""Watching a record as it grows: the first readable file, the read-update-print loop with
its stop on Ctrl-C or SIGTERM, and what a monitoring run says at its end.

`watch` drives a `Follower` until the data end (or, following, until a signal) and writes
each update as a JSON line and a running text line; `first_record` waits for a file being
started (`mpmkit.errors.NoDataYet`) while following.
"""

from __future__ import annotations

import io
import json
import math
import signal
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import TextIO

from mpmkit.data import Record, SqlSource
from mpmkit.detection import Tolerances
from mpmkit.errors import DataError, MpmkitError, NoDataYet, SettingsError
from mpmkit.limits import MAX_CONFIDENCE
from mpmkit.monitoring._follow import Follower, data_files
from mpmkit.monitoring._monitor import Monitor, MonitorSettings
from mpmkit.monitoring._opcua import OpcUaFollower, OpcUaSource
from mpmkit.monitoring._sql_follow import SqlFollower

__all__ = [
    "WatchSettings",
    "check_alarm_confidence",
    "check_poll",
    "first_record",
    "no_window_text",
    "run_monitor",
    "summary_line",
    "timeline_files",
    "watch",
]


class _Stop(BaseException):
    """SIGTERM or SIGHUP, raised in the main thread where Ctrl-C would be: a
    BaseException, as KeyboardInterrupt is, so no ``except Exception`` on the way (a live
    source's retry on a network error) can swallow the stop."""


def _raise_stop(signum, frame) -> None:
    raise _Stop


def _no_nan(v):
    raise TypeError(f"{v!r} is not JSON")


@dataclass(frozen=True)
class WatchSettings:
    """How `watch` runs: keep reading (``follow``) every ``poll`` seconds, print a line per
    update unless ``quiet``, write JSON lines to ``jsonl`` (a path, ``"-"`` for standard
    output, or None); and what `run_monitor` writes at the end: the timeline figure
    (``plot``) and page (``html``), overwriting them with ``force``.

    Examples
    --------
    >>> WatchSettings(follow=True, poll=0.5).poll
    0.5
    """

    follow: bool = False
    poll: float = 2.0
    quiet: bool = False
    jsonl: str | None = None
    plot: str | None = None
    html: str | None = None
    force: bool = False


def check_poll(poll: float) -> float:
    """``poll`` if it is a number of seconds from 0.05 to 3600, else `SettingsError`.

    Returns
    -------
    float
        ``poll``.

    Examples
    --------
    >>> check_poll(2.0)
    2.0
    """
    if not (math.isfinite(poll) and 0.05 <= poll <= 3600):
        raise SettingsError(f"--poll {poll!r}: seconds from 0.05 to 3600")
    return poll


def check_alarm_confidence(level: float, direction_confidence: float) -> float:
    """``level`` if it lies from the verdicts' ``direction_confidence`` to
    `MAX_CONFIDENCE`, else `SettingsError`.

    Returns
    -------
    float
        ``level``.

    Examples
    --------
    >>> check_alarm_confidence(0.999999, 0.998)
    0.999999
    """
    if not (math.isfinite(level) and direction_confidence <= level <= MAX_CONFIDENCE):
        raise SettingsError(
            f"--alarm-confidence {level!r}: from {direction_confidence} (the verdicts' "
            f"direction level) to {MAX_CONFIDENCE}"
        )
    return level


def first_record(data: Path, read: Callable[[Path], Record], follow: bool, poll: float) -> Record:
    """The first readable record under ``data`` (its model is the monitor's); with
    ``follow``, waited for while the file or folder holds no data yet (`NoDataYet`).

    Returns
    -------
    Record
        The first file's record as ``read`` reads it.

    Examples
    --------
    >>> first_record(Path("no-such-file.csv"), None, False, 1.0)
    Traceback (most recent call last):
    mpmkit.errors.DataError: no-such-file.csv: no such file or folder
    """
    if not data.exists():
        raise DataError(f"{data}: no such file or folder")

    def attempt() -> Record:
        files = data_files(data)
        if not files:
            raise NoDataYet(f"{data}: no .csv or .parquet file in the folder")
        return read(files[0])

    return _until_data(attempt, follow, poll)


def _until_data(attempt: Callable[[], Record], follow: bool, poll: float) -> Record:
    """``attempt()``'s record, its warnings left for the follow to say; with ``follow``,
    tried again every ``poll`` seconds while it finds no data yet (`NoDataYet`)."""
    while True:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return attempt()
        except NoDataYet:
            if not follow:
                raise
        try:
            time.sleep(poll)
        except KeyboardInterrupt:
            raise SettingsError("stopped before any data arrived") from None


def _sink(jsonl: str | None) -> TextIO | None:
    if jsonl == "-":
        return sys.stdout
    return open(jsonl, "w", encoding="utf-8") if jsonl else None


def watch(
    follower: Follower, text: TextIO, settings: WatchSettings
) -> tuple[bool, Exception | None]:
    """Read, update and print until the data end (or, following, a stop by Ctrl-C,
    SIGTERM or SIGHUP): each window as a JSON line and, unless quiet, a text line; each
    alarm's text; the follower's notes as warnings on standard error.

    Returns
    -------
    tuple of (bool, Exception or None)
        Whether a signal stopped it, and the error that ended a following run (bad data
        arriving: what came before is kept).

    Examples
    --------
    >>> WatchSettings().follow  # watch(follower, sys.stdout, WatchSettings()) reads once
    False
    """
    unit = follower.monitor.model.time_unit
    sink = _sink(settings.jsonl)
    bar = _progress_bar(follower) if not settings.follow and sys.stderr.isatty() else None
    # SIGHUP (the terminal closed) stops as SIGTERM does, unless it is ignored (nohup)
    hup = [signal.SIGHUP] if signal.getsignal(signal.SIGHUP) is not signal.SIG_IGN else []
    previous = {s: signal.signal(s, _raise_stop) for s in [signal.SIGTERM, *hup]}
    said = 0
    try:
        while True:
            windows = follower.update()
            for note in follower.notes[said:]:
                print(f"warning: {note}", file=sys.stderr)
            said = len(follower.notes)
            for w in windows:
                if sink is not None:
                    sink.write(json.dumps(w.to_dict(), allow_nan=False, default=_no_nan) + "\n")
                    sink.flush()
                if not settings.quiet:
                    print(w.line(unit), file=text, flush=True)
                for a in w.alarms:
                    print(a.text(), file=text, flush=True)
                for change in w.below_loss:  # confirmed, but not shown to matter
                    print("not raised, " + change.removeprefix("ALARM "), file=text, flush=True)
            if not settings.follow:
                return False, None
            time.sleep(settings.poll)
    except (KeyboardInterrupt, _Stop):
        return True, None
    except MpmkitError as exc:
        if not settings.follow:
            raise
        return False, exc
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if bar is not None:
            bar.close()
        follower.close()
        if sink is not None and sink is not sys.stdout:
            sink.close()


def _progress_bar(follower: Follower):
    """A bar on standard error for a batch run: samples fed, updates and alarms so far."""
    from tqdm import tqdm

    bar = tqdm(total=0, unit=" samples", file=sys.stderr, leave=False, dynamic_ncols=True)
    mon = follower.monitor

    def show(fed: int, total: int) -> None:
        bar.total = total
        bar.n = fed
        model = sum(a.kind == "model" for a in mon.alarms)
        bar.set_postfix_str(f"{mon.updates} updates, {model} model alarms", refresh=False)
        bar.refresh()

    follower.progress = show
    return bar


def no_window_text(monitor) -> str:
    """Why a monitoring run gave no window: the samples read against those the first
    window needs (a warm-up and the reference window).

    Returns
    -------
    str
        One sentence.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> m = NS(model=NS(time_unit="h", sample_time=1.0), n_seen=5, n_warm=2, n_window=24)
    >>> no_window_text(m)[:60]
    'no window: 5 samples read (5 h); the first window needs 26 h'
    """
    unit, ts = monitor.model.time_unit, monitor.model.sample_time
    return (
        f"no window: {monitor.n_seen} samples read ({monitor.n_seen * ts:g} {unit}); the first "
        f"window needs {(monitor.n_warm + monitor.n_window) * ts:g} {unit} (a warm-up and the "
        "reference window)"
    )


def summary_line(monitor) -> str:
    """A monitoring run in one line: updates, model alarms, noise changes, the reference
    window and the false model alarms per 30 days the intervals imply (their median).

    Returns
    -------
    str
        The line.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> m = NS(rates=[0.1, 0.2, 0.3], model=NS(time_unit="h"), alarms=[], updates=4,
    ...        reference=(0.0, 24.0))
    >>> summary_line(m)[:42]
    '4 updates, 0 model alarms, 0 noise changes'
    """
    rates, unit = monitor.rates, monitor.model.time_unit
    n_model = sum(a.kind == "model" for a in monitor.alarms)
    return (
        f"{monitor.updates} updates, {n_model} model alarms, {len(monitor.alarms) - n_model} "
        f"noise changes; reference window {monitor.reference[0]:g}–{monitor.reference[1]:g} "
        f"{unit}; the intervals imply at most {sorted(rates)[len(rates) // 2]:.3g} false model "
        "alarms per 30 days"
    )


def timeline_files(
    monitor, data: str, plot: str | None, html: str | None, force: bool = False
) -> list[str]:
    """Write the timeline figure (``plot``) and page (``html``) of a monitoring run of
    ``data``, each when asked for.

    Returns
    -------
    list of str
        One line per file written (``figure: …``, ``report: …``).

    Examples
    --------
    >>> timeline_files(None, "d.csv", None, None)
    []
    """
    from mpmkit.files import write_atomic, write_text_atomic

    lines = []
    if not (plot or html):
        return lines
    from mpmkit.monitoring._plots import plot_timeline, timeline_html

    fig = plot_timeline(monitor)  # drawn once for both files
    png = None
    if plot:
        fmt = Path(plot).suffix.lstrip(".").lower()
        if fmt == "png":  # rendered once: the page embeds the same image
            buf = io.BytesIO()
            fig.savefig(buf, dpi=100, format="png")
            png = buf.getvalue()
            write_atomic(plot, lambda tmp: Path(tmp).write_bytes(png), force)
        else:
            write_atomic(plot, lambda tmp: fig.savefig(tmp, dpi=100, format=fmt), force)
        lines.append(f"figure: {plot}")
    if html:
        page = write_text_atomic(html, timeline_html(monitor, data, fig, png), force=force)
        lines.append(f"report: {page}")
    return lines


def _first_rows(source: SqlSource, read: Callable, follow: bool, poll: float) -> Record:
    """The database's rows now (waited for while the table has none, following)."""
    return _until_data(lambda: read(None)[0], follow, poll)


def run_monitor(
    data: Path | SqlSource, read: Callable, window: dict, how: WatchSettings, text: TextIO
) -> int:
    """Monitor the record under ``data`` (read with ``read``): a `Monitor` of the first
    file's model with the ``window`` settings (``window``, ``every``, ``persist``,
    ``alarm_confidence``; optional ``alarm_on``, ``performance_loss``, ``profile``) and
    its MPC tuning, `watch`-ed as ``how`` says, then its summary and timeline files
    printed to ``text``. ``data`` a `SqlSource`: ``read(since)`` is
    `mpmkit.data.read_sql_since`'s, and the table is followed by `SqlFollower`.

    Returns
    -------
    int
        The exit status: 0, or 2 when bad data ended a following run.

    Examples
    --------
    >>> run_monitor(Path("no-such-file.csv"), None, {}, WatchSettings(), sys.stdout)
    Traceback (most recent call last):
    mpmkit.errors.DataError: no-such-file.csv: no such file or folder
    """
    sql, opc = isinstance(data, SqlSource), isinstance(data, OpcUaSource)
    if opc:  # a live server: the model and tuning are the model file's
        first = SimpleNamespace(model=data.model, tuning=data.tuning)
    else:
        first = (_first_rows if sql else first_record)(data, read, how.follow, how.poll)
    tol = Tolerances()
    level = check_alarm_confidence(window["alarm_confidence"], tol.direction_confidence)
    settings = MonitorSettings(
        window=window["window"],
        every=window["every"],
        tolerances=tol,
        persist=window["persist"],
        alarm_confidence=level,
        history=100,  # the JSON lines hold every update; memory holds the last ones
        alarm_on=window.get("alarm_on", "any"),
        performance_loss=window.get("performance_loss"),
        profile=window.get("profile"),
    )
    mon = Monitor(first.model, settings, tuning=first.tuning)
    name = data.where if sql or opc else str(data)
    if opc:
        follower = OpcUaFollower(data, mon)
    else:
        follower = SqlFollower(name, mon, read) if sql else Follower(data, mon, read)
    stopped, failed = watch(follower, text, how)
    if not mon.updates:
        msg = no_window_text(mon) + ("; no timeline written" if how.plot or how.html else "")
        if not how.follow and failed is None:
            raise DataError(f"{name}: {msg}")
        print(msg, file=text)
    else:
        lines = timeline_files(mon, name, how.plot, how.html, how.force)
        print("\n".join([summary_line(mon), *lines]), file=text)
    if stopped:
        print("stopped", file=text)
    if failed is not None:
        print(f"mpmkit: error: {failed}", file=sys.stderr)
        return 2
    return 0
