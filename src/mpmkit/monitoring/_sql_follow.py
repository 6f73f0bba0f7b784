"""Following a database table as it grows (``monitor --source URL --follow``).

Each poll reads the rows from the last one fed on (`mpmkit.data.read_sql_since`: the
database's own time value of that row, so a table of any size is read anew only from
there), and feeds the rows after it. A poll that finds that row changed, or fewer rows
than before from it, stops the follow: rows written into the past are not a
continuation. A jump in time is a gap (`Monitor.gap`), as in a file.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np

from mpmkit.data import Record
from mpmkit.errors import DataError, NoDataYet
from mpmkit.monitoring._follow import FollowedFileChanged
from mpmkit.monitoring._monitor import Monitor, WindowResult

__all__ = ["SqlFollower"]


class SqlFollower:
    """Feeds a `Monitor` from a database table, read by ``read(since)`` → (record, the
    database's time of its last row, rows read); the interface of `Follower`.

    Examples
    --------
    >>> import sqlite3, tempfile
    >>> from mpmkit.data import SqlSource, read_sql_since
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.monitoring import MonitorSettings
    >>> from mpmkit.simulation import simulate
    >>> model = wood_berry()
    >>> rec = simulate(model, "none", duration=400, seed=1, noise={"XD": 0.01, "XB": 0.005})
    >>> db = tempfile.mkdtemp() + "/wb.db"
    >>> with sqlite3.connect(db) as con:
    ...     _ = rec.to_pandas().to_sql("wb", con, index=False)
    >>> src = SqlSource("sqlite:///" + db, table="wb")
    >>> monitor = Monitor(model, MonitorSettings(window=200, every=50, warmup=0))
    >>> follower = SqlFollower(src.where, monitor, lambda s: read_sql_since(src, model, s))
    >>> len(follower.update()), follower.update()  # five windows, then nothing new
    (5, [])
    """

    def __init__(self, where: str, monitor: Monitor, read: Callable[[object], tuple]):
        self.where = where
        self.monitor = monitor
        self.read = read
        self._since: object = None  # the database's time of the last row fed
        self._anchor: tuple[np.ndarray, np.ndarray] | None = None  # that row's values
        self._last_time: float | None = None  # its time, model unit, on the monitor's axis
        self.notes: list[str] = []
        self.progress: Callable[[int, int], None] | None = None

    def close(self) -> None:
        """Nothing to release: each read opens and closes its own connection."""

    def _read(self) -> tuple[Record, object, int] | None:
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always")
            try:
                got = self.read(self._since)
            except NoDataYet:
                return None
        for w in said:
            text = str(w.message)
            if (
                not any(k in text for k in ("segment", "row(s)", "jump"))
                and text not in self.notes
            ):
                self.notes.append(text)
        return got

    def update(self) -> list[WindowResult]:
        """Feed the rows after the last one fed; the windows they complete."""
        got = self._read()
        if got is None:
            return []
        rec, last, rows = got
        if rows != rec.n_samples:
            raise DataError(
                f"{self.where}: {rows} rows made {rec.n_samples} samples (data faster than "
                "the model's sample time, averaged): --follow reads a table at the model's "
                "sample time; monitor it without --follow, or store it at that rate"
            )
        start = 0
        if self._anchor is not None:
            u0, y0 = self._anchor
            if not (np.allclose(rec.u[0], u0, equal_nan=True)
                    and np.allclose(rec.y[0], y0, equal_nan=True)):  # fmt: skip
                raise FollowedFileChanged(
                    f"{self.where}: the last row read changed while followed; the follow "
                    f"stops (the timeline holds the {self.monitor.updates} updates before)"
                )
            start = 1
        if rec.n_samples <= start:
            return []
        offset = 0.0 if self._last_time is None else self._last_time - rec.time[0]
        done = self._feed(rec, start, rec.time + offset)
        self._since, self._anchor = last, (rec.u[-1].copy(), rec.y[-1].copy())
        return done

    def _feed(self, rec: Record, start: int, t: np.ndarray) -> list[WindowResult]:
        ts, done = self.monitor.model.sample_time, []
        for seg in rec.segment_slices():
            lo, hi = max(seg.start, start), seg.stop
            if lo >= hi:
                continue
            follows = self._last_time is not None and abs(t[lo] - self._last_time - ts) < 0.5 * ts
            if self._last_time is not None and not follows:
                self.monitor.gap()
                self.notes.append(
                    f"{self.where}: gap from {self._last_time:g} to {t[lo]:g} "
                    f"{self.monitor.model.time_unit}: the responses restart from rest after it"
                )
            done += self.monitor.feed(rec.u[lo:hi], rec.y[lo:hi], t[lo:hi])
            self._last_time = float(t[hi - 1])
            if self.progress is not None:
                self.progress(hi - start, rec.n_samples - start)
        return done
