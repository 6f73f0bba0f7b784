"""Reading a record that grows: a CSV another process appends to, or a folder of files.

`Follower.update` reads what is complete now (a CSV up to its last whole line: a line
being written is left for the next read; a Parquet file that does not read yet is tried
again), feeds the samples the monitor has not seen, and returns the windows they complete.
A jump in time between two samples, or the start of a new file that does not follow on,
is a gap (`Monitor.gap`).

Each CSV read is identified by its device and inode and a digest of its first 4 kiB; a
Parquet file (which grows only by being written anew) by its first rows and row count. A
followed file that shrinks, whose beginning changes (another run's file moved over it, a
rewrite) or that is deleted stops the follow with `FollowedFileChanged`, naming what
happened: rows past the old length of a different file are not a continuation. A CSV
saved under a new inode with the same beginning (an atomic save) is read on, with a note;
in a followed folder, a file removed after it was read (a retention job) is a note.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mpmkit.data import Record
from mpmkit.errors import DataError, NoDataYet
from mpmkit.monitoring._monitor import Monitor, WindowResult

__all__ = ["DATA_SUFFIXES", "NOT_YET", "FollowedFileChanged", "Follower", "data_files"]

DATA_SUFFIXES = (".csv", ".parquet", ".pq")
#: What a CSV being started says when read: not an error yet, the next read may have rows.
NOT_YET = ("no data rows", "empty", "fewer than 2 rows")


#: Bytes of a file's beginning that identify it.
HEAD_BYTES = 4096


class FollowedFileChanged(DataError):
    """A followed file was truncated, replaced, rewritten or deleted: the follow stops.

    Examples
    --------
    >>> issubclass(FollowedFileChanged, DataError)
    True
    """


def _head_digest(path: Path, n: int) -> bytes:
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read(n)).digest()


def data_files(path: Path) -> list[Path]:
    """``path`` itself, or the data files of the folder ``path`` in name order.

    Returns
    -------
    list of Path
        ``[path]`` for a file; else the folder's files ending in one of `DATA_SUFFIXES`.

    Examples
    --------
    >>> folder = Path(tempfile.mkdtemp())
    >>> for name in ("b.csv", "a.parquet", "notes.txt"):
    ...     _ = (folder / name).write_text("", encoding="utf-8")
    >>> [p.name for p in data_files(folder)]
    ['a.parquet', 'b.csv']
    >>> data_files(folder / "b.csv") == [folder / "b.csv"]
    True
    """
    if path.is_file():
        return [path]
    return sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in DATA_SUFFIXES)


class Follower:
    """Feeds a `Monitor` from ``path`` (a data file or a folder of them, in name order),
    read by ``read`` (a path → `Record`, e.g. `mpmkit.read_record` with the model).

    Examples
    --------
    >>> from mpmkit.data import read_record
    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.monitoring import MonitorSettings
    >>> from mpmkit.simulation import simulate
    >>> model = wood_berry()
    >>> rec = simulate(model, "none", duration=400, seed=1, noise={"XD": 0.01, "XB": 0.005})
    >>> path = rec.write(Path(tempfile.mkdtemp()) / "wb.csv")
    >>> monitor = Monitor(model, MonitorSettings(window=200, every=50, warmup=0))
    >>> follower = Follower(path, monitor, lambda p: read_record(p, model))
    >>> len(follower.update()), follower.update()  # five windows, then nothing new
    (5, [])
    >>> follower.close()
    """

    def __init__(self, path: str | Path, monitor: Monitor, read: Callable[[Path], Record]):
        self.path = Path(path)
        if not self.path.exists():
            raise DataError(f"{self.path}: no such file or folder")
        if self.path.is_file() and self.path.suffix.lower() not in DATA_SUFFIXES:
            raise DataError(f"{self.path}: not a .csv or .parquet file")
        self.monitor = monitor
        self.read = read
        self._fed: dict[Path, int] = {}  # rows of each file fed
        self._seen: dict[Path, tuple[int, float]] = {}  # (size, mtime) at the last read
        self._last_time: float | None = None
        #: (device, inode, size, head length, head digest) of each file at its last read
        self._ident: dict[Path, tuple[int, int, int, int, bytes]] = {}
        self._first: dict[Path, np.ndarray] = {}  # each file's first rows, as first read
        self._tmp = tempfile.TemporaryDirectory(prefix="mpmkit-follow-")
        #: what the reads said (data warnings, gaps), each once; the caller prints them
        self.notes: list[str] = []
        #: called as ``progress(fed, total)`` with the samples of the current read fed so
        #: far: a long batch run feeds in about 200 pieces (the same windows as in one)
        self.progress: Callable[[int, int], None] | None = None

    def close(self) -> None:
        self._tmp.cleanup()

    def files(self) -> list[Path]:
        if not self.path.exists():
            raise FollowedFileChanged(self._stopped(self.path, "was deleted"))
        return data_files(self.path)

    def update(self) -> list[WindowResult]:
        """Feed whatever became complete since the last call; the windows it completes.

        Raises `FollowedFileChanged` when a file read before is gone, shorter or begins
        otherwise than it did."""
        done: list[WindowResult] = []
        for f in list(self._ident):
            if not f.exists():
                if f == self.path:  # the followed file itself
                    raise FollowedFileChanged(self._stopped(f, "was deleted"))
                self._note(f"{f.name}: removed from the folder after it was read")
                for known in (self._ident, self._seen, self._fed, self._first):
                    known.pop(f, None)
        for f in self.files():
            stat = f.stat()
            key = (stat.st_size, stat.st_mtime, stat.st_ino)
            if self._seen.get(f) == key:
                continue
            self._check_identity(f, stat)
            rec = self._complete(f)
            if rec is None:
                continue
            self._seen[f] = key
            self._remember(f, stat)
            done += self._feed(f, rec)
        return done

    def _stopped(self, f: Path, what: str) -> str:
        n = self.monitor.updates
        return (
            f"{f}: {what} while followed; the follow stops (the timeline holds the {n} "
            f"update{'' if n == 1 else 's'} read before)"
        )

    def _check_identity(self, f: Path, stat: os.stat_result) -> None:
        known = self._ident.get(f)
        if known is None or f.suffix.lower() != ".csv":  # Parquet: checked by its rows
            return
        dev, ino, size, n, digest = known
        if stat.st_size < size:
            raise FollowedFileChanged(
                self._stopped(f, f"was truncated from {size:,} to {stat.st_size:,} bytes")
            )
        moved = (stat.st_dev, stat.st_ino) != (dev, ino)
        if _head_digest(f, n) != digest:
            what = "was replaced by another file" if moved else "was rewritten"
            raise FollowedFileChanged(self._stopped(f, f"{what} (its first {n:,} bytes differ)"))
        if moved:
            self._note(
                f"{f.name}: saved anew (another inode) with the same beginning; read on as "
                "its continuation"
            )

    def _remember(self, f: Path, stat: os.stat_result) -> None:
        n = min(stat.st_size, HEAD_BYTES)
        self._ident[f] = (stat.st_dev, stat.st_ino, stat.st_size, n, _head_digest(f, n))

    def _complete(self, f: Path) -> Record | None:
        """The file's complete part as a record (None: nothing complete or not readable
        yet)."""
        if f.suffix.lower() != ".csv":
            try:
                return self._read(f)
            except (DataError, OSError):  # a Parquet file still being written
                return None
        data = f.read_bytes()
        end = data.rfind(b"\n")
        if end < 0:
            return None
        part = Path(self._tmp.name) / f.name
        part.write_bytes(data[: end + 1])
        try:
            return self._read(part, f)
        except NoDataYet:
            return None

    def _read(self, path: Path, name: Path | None = None) -> Record:
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always")
            try:
                rec = self.read(path)
            except DataError as exc:
                if name is not None:
                    raise type(exc)(str(exc).replace(str(path), str(name))) from None
                raise
        for w in said:
            # gaps are said per gap below; the rest (averaging, a mapped tag not in the
            # file, …) once, without the part that grows with the file
            text = str(w.message).replace(str(path), str(name or path))
            if not any(w in text for w in ("segment", "row(s)", "jump")):
                self._note(text)
        return rec

    def _note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

    def _feed(self, f: Path, rec: Record) -> list[WindowResult]:
        start = self._fed.get(f, 0)
        first = np.concatenate([rec.u[:8].ravel(), rec.y[:8].ravel()])  # read alike each time
        if f in self._first and not np.array_equal(first, self._first[f], equal_nan=True):
            raise FollowedFileChanged(
                self._stopped(f, "was replaced by another file (its first rows differ)")
            )
        if rec.n_samples < start:
            raise FollowedFileChanged(
                self._stopped(f, f"now holds {rec.n_samples} samples, fewer than the {start} read")
            )
        self._first.setdefault(f, first)
        if rec.n_samples <= start:
            return []
        done: list[WindowResult] = []
        ts = self.monitor.model.sample_time
        for seg in rec.segment_slices():
            lo, hi = max(seg.start, start), seg.stop
            if lo >= hi:
                continue
            t = rec.time[lo:hi]
            follows = self._last_time is not None and abs(t[0] - self._last_time - ts) < 0.5 * ts
            if self._last_time is not None and not follows:
                self.monitor.gap()
                self._note(
                    f"{f.name}: gap from {self._last_time:g} to {t[0]:g} "
                    f"{self.monitor.model.time_unit}: the responses restart from rest after "
                    f"it and {self.monitor.n_warm * ts:g} {self.monitor.model.time_unit} of "
                    "warm-up are left out"
                )
            done += self._feed_pieces(rec, lo, hi, t, start)
            self._last_time = float(np.asarray(t)[-1])
        self._fed[f] = rec.n_samples
        return done

    def _feed_pieces(self, rec: Record, lo: int, hi: int, t: np.ndarray, start: int) -> list:
        """Feed rows lo … hi − 1 (times ``t``) of a read whose new rows begin at ``start``,
        in pieces when someone watches the progress."""
        if self.progress is None:
            return self.monitor.feed(rec.u[lo:hi], rec.y[lo:hi], t)
        step = max(self.monitor.n_every, (rec.n_samples - start) // 200)
        done = []
        for a in range(lo, hi, step):
            b = min(a + step, hi)
            done += self.monitor.feed(rec.u[a:b], rec.y[a:b], t[a - lo : b - lo])
            self.progress(b - start, rec.n_samples - start)
        return done
