"""A live OPC UA server as the monitor's source (``monitor --source opc.tcp://… --node``).

Each poll reads the history of every mapped node since the last sample fed (OPC UA
HistoryRead, raw values with their source timestamps; `asyncua`'s client), and feeds the
samples every node has a value for. A sample is its source timestamp, so a server that
restarts (or a connection that drops) loses nothing and repeats nothing: the next poll
after the reconnection reads on from the last timestamp fed, from the server's history.
The loss and the reconnection are said once each; the client retries every poll.

Samples are checked as a file's time axis is: at the model's sample time (1 %), a jump
of more than 1.5 samples or a missing, bad or non-finite value is a gap.
"""

from __future__ import annotations

import datetime as dt
import math
import re
from dataclasses import dataclass

import numpy as np

from mpmkit.errors import DataError, SettingsError
from mpmkit.models import TIME_UNITS, ProcessModel
from mpmkit.monitoring._monitor import Monitor, WindowResult

__all__ = ["OpcUaFollower", "OpcUaSource", "parse_nodes"]

#: The history read's end: every value the server holds (a simulated plant may stamp
#: its samples ahead of the wall clock).
_END = dt.datetime(9999, 1, 1, tzinfo=dt.UTC)
_START = dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
_NODE = re.compile(r"^(ns=\d+;)?[isgb]=.+$")


def parse_nodes(items: list[str], model: ProcessModel) -> dict[str, str]:
    """``--node NAME=NODEID`` (repeatable) as {model variable: node id}; every MV and CV
    must be mapped.

    Returns
    -------
    dict
        Variable name → OPC UA node id (``ns=2;i=1001``, ``ns=3;s=Mill.CFF``).

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> parse_nodes(["R=ns=2;i=1", "S=ns=2;i=2", "XD=ns=2;i=3", "XB=ns=2;i=4"],
    ...             wood_berry())["XD"]
    'ns=2;i=3'
    """
    names = [*model.input_names, *model.output_names]
    out: dict[str, str] = {}
    for item in items:
        name, sep, node = item.partition("=")
        if not sep or not _NODE.match(node.strip()):
            raise SettingsError(f"--node {item!r}: give NAME=NODEID, e.g. CFF='ns=2;i=1001'")
        if name.strip() not in names:
            raise SettingsError(
                f"--node {item!r}: {name.strip()!r} is not a variable of model {model.name} "
                f"({', '.join(names)})"
            )
        out[name.strip()] = node.strip()
    missing = [n for n in names if n not in out]
    if missing:
        raise SettingsError(f"--node: no node for {', '.join(missing)} (every MV and CV)")
    return out


@dataclass(frozen=True)
class OpcUaSource:
    """An OPC UA server, the model's variables mapped to its nodes, the model and tuning.

    Examples
    --------
    >>> OpcUaSource("opc.tcp://127.0.0.1:4840/plant", {}, None).where
    'opc.tcp://127.0.0.1:4840/plant'
    """

    url: str
    nodes: dict[str, str]
    model: ProcessModel | None
    tuning: object = None
    timeout: float = 5.0

    @property
    def where(self) -> str:
        return re.sub(r"(://[^:/@]+:)[^@]*@", r"\1***@", self.url)


def _value(dv) -> tuple[dt.datetime | None, float]:
    """A DataValue's source timestamp (UTC) and value (NaN when bad or not a number)."""
    t = dv.SourceTimestamp or dv.ServerTimestamp
    if t is not None and t.tzinfo is None:
        t = t.replace(tzinfo=dt.UTC)
    good = dv.StatusCode is None or dv.StatusCode.is_good()
    try:
        v = float(dv.Value.Value) if good and dv.Value is not None else math.nan
    except (TypeError, ValueError):
        v = math.nan
    return t, v if math.isfinite(v) else math.nan


class OpcUaFollower:
    """Feeds a `Monitor` from an `OpcUaSource`; the interface of `Follower`.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.monitoring import MonitorSettings
    >>> model = wood_berry()
    >>> f = OpcUaFollower(OpcUaSource("opc.tcp://127.0.0.1:9/none", {}, model),
    ...                   Monitor(model, MonitorSettings(window=200, every=50, warmup=0)))
    >>> f.update(), "cannot reach" in f.notes[0]  # no server there: said, retried next poll
    ([], True)
    """

    def __init__(self, source: OpcUaSource, monitor: Monitor):
        self.source = source
        self.monitor = monitor
        self.notes: list[str] = []
        self.progress = None
        self._client = None
        self._nodes: dict[str, object] = {}
        self._last: dt.datetime | None = None  # source timestamp of the last sample fed
        self._t0: dt.datetime | None = None
        self._lost = False
        self._order = [*monitor.model.input_names, *monitor.model.output_names]
        #: the client's event-loop thread, one for every reconnection; a daemon, so a
        #: connection that failed half-way never keeps the process from ending
        self._loop = None

    def close(self) -> None:
        self._drop()
        if self._loop is not None:
            self._loop.stop()
            self._loop = None

    def _drop(self) -> None:
        if self._client is not None:
            try:
                self._client.disconnect()
            except Exception:  # already gone: nothing to close
                pass
        self._client, self._nodes = None, {}

    def _connect(self) -> None:
        import logging

        from asyncua.sync import Client, ThreadLoop

        # its session notes ("Requested session timeout …") are not the user's business;
        # what matters (a lost connection, a reconnection) is said in the notes
        logging.getLogger("asyncua").setLevel(logging.ERROR)

        if self._loop is None:
            self._loop = ThreadLoop(timeout=10 * self.source.timeout)
            self._loop.daemon = True
            self._loop.start()
        client = Client(self.source.url, timeout=self.source.timeout, tloop=self._loop)
        self._client = client  # dropped (and its socket closed) if connecting fails
        client.connect()
        from asyncua import ua

        for name in self._order:
            node = client.get_node(self.source.nodes[name])
            try:
                node.read_value()
            except ua.UaStatusCodeError as exc:
                self._drop()
                raise DataError(
                    f"{self.source.where}: node {self.source.nodes[name]} ({name}): "
                    f"{type(exc).__name__}: is it on the server?"
                ) from None
            self._nodes[name] = node

    def _history(self) -> dict[str, list]:
        start = self._last or _START
        return {n: node.read_raw_history(start, _END, 0) for n, node in self._nodes.items()}

    def update(self) -> list[WindowResult]:
        """Read what the server holds since the last sample fed; the windows it completes."""
        try:
            if self._client is None:
                self._connect()
                if self._lost:
                    self.notes.append(
                        f"{self.source.where}: reconnected; reading on from "
                        f"{self._last.isoformat() if self._last else 'the start'}"
                    )
                    self._lost = False
            history = self._history()
        except DataError:
            raise
        except Exception as exc:  # the network or the server: retried at the next poll
            self._drop()
            if not self._lost:
                what = "lost the connection to" if self._last else "cannot reach"
                self.notes.append(
                    f"{what} {self.source.where} ({type(exc).__name__}: {exc}); retrying "
                    "every poll, nothing is lost while the server keeps its history"
                )
                self._lost = True
            return []
        return self._feed(history)

    def _table(self, history: dict[str, list]) -> tuple[list[dt.datetime], np.ndarray]:
        """The timestamps after the last fed that every node has reached, and their
        values (NaN where a node has none at a time)."""
        per: dict[str, dict[dt.datetime, float]] = {}
        for name, values in history.items():
            per[name] = {t: v for t, v in map(_value, values) if t is not None}
        ends = [max(d) for d in per.values() if d]
        if len(ends) < len(self._order):
            return [], np.empty((0, len(self._order)))
        upto = min(ends)  # a time some nodes have not reached yet waits for the next poll
        times = sorted({t for d in per.values() for t in d if t <= upto and
                        (self._last is None or t > self._last)})  # fmt: skip
        values = np.array([[per[n].get(t, math.nan) for n in self._order] for t in times])
        return times, values.reshape(len(times), len(self._order))

    def _feed(self, history: dict[str, list]) -> list[WindowResult]:
        times, values = self._table(history)
        if not times:
            return []
        model = self.monitor.model
        ts = model.sample_time
        if self._t0 is None:
            self._t0 = times[0]
        sec = np.array([(t - self._t0).total_seconds() for t in times])
        t = sec / TIME_UNITS[model.time_unit]
        prev = None if self._last is None else (self._last - self._t0).total_seconds()
        steps = np.diff(np.concatenate([[t[0] - ts if prev is None else
                                         prev / TIME_UNITS[model.time_unit]], t]))  # fmt: skip
        bad = (np.abs(steps - ts) > 0.01 * ts) & (steps < 1.5 * ts)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise DataError(
                f"{self.source.where}: samples at {times[k].isoformat()} come "
                f"{steps[k] * TIME_UNITS[model.time_unit]:g} s after the one before; the "
                f"model's sample time is {ts * TIME_UNITS[model.time_unit]:g} s (a live source "
                "is read at the model's sample time)"
            )
        done: list[WindowResult] = []
        nu = len(model.inputs)
        ok = np.all(np.isfinite(values), axis=1)

        def flush(a: int | None, b: int) -> None:
            if a is not None and b > a:
                done.extend(self.monitor.feed(values[a:b, :nu], values[a:b, nu:], t[a:b]))

        first = None  # the first sample of the run of whole samples being gathered
        for k in range(len(times)):
            if not ok[k]:  # a missing, bad or non-finite value: a gap
                flush(first, k)
                self.monitor.gap()
                first = None
            elif steps[k] > 1.5 * ts:  # a jump in time: a gap before this sample
                flush(first, k)
                self.monitor.gap()
                first = k
            elif first is None:
                first = k
        flush(first, len(times))
        self._last = times[-1]
        return done
