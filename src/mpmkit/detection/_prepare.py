"""Stage 1 of both estimators: a record made ready for estimation (sampling checks, warm-up,
gap-free segments, MVs that never move, CVs that never change).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpmkit.data import Record
from mpmkit.detection._result import PMRSettings
from mpmkit.detection._verdicts import ChannelFit, inconclusive_fit
from mpmkit.errors import DataError
from mpmkit.limits import never_moves
from mpmkit.models import ProcessModel

__all__ = []


@dataclass(frozen=True)
class Prepared:
    """A record made ready for estimation: deviation signals per gap-free segment.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.models import wood_berry
    >>> record = mpmkit.simulate(wood_berry(), hours=8, seed=0)
    >>> prep = prepare_record(record, PMRSettings())
    >>> prep.skip, prep.still, prep.n_cost
    (0, [], 480)
    """

    record: Record
    segments: list[slice]
    skip: int
    still: list[int]
    notes: list[str]
    #: rows whose CV never changes (a dead sensor): nothing to fit
    dead: tuple[int, ...] = ()

    @property
    def model(self) -> ProcessModel:
        return self.record.model

    @property
    def n_cost(self) -> int:
        return sum(max(s.stop - s.start - self.skip, 0) for s in self.segments)

    @property
    def longest(self) -> int:
        return max((s.stop - s.start - self.skip for s in self.segments), default=0)


def _check_sampling(record: Record) -> None:
    t = record.time
    ts = record.model.sample_time
    where = record.meta.get("source", "record")
    if t.size < 2:
        raise DataError(f"{where}: fewer than 2 samples")
    for seg in record.segment_slices():
        dt = np.diff(t[seg])
        bad = np.flatnonzero(np.abs(dt - ts) > 1e-6 * ts + 1e-9 * abs(t).max())
        if bad.size:
            k = bad[0] + (seg.start or 0)
            raise DataError(
                f"{where}: sample interval {dt[bad[0]]:.6g} {record.model.time_unit} at row "
                f"{k + 2} differs from the model's sample time {ts:.6g} "
                f"{record.model.time_unit}"
            )
    for name, arr in (("MV", record.u), ("CV", record.y)):
        if not np.all(np.isfinite(arr)):
            r, c = np.argwhere(~np.isfinite(arr))[0]
            names = record.model.input_names if name == "MV" else record.model.output_names
            raise DataError(f"{where}: non-finite {names[c]} at row {r + 1}")


def prepare_record(record: Record, settings: PMRSettings) -> Prepared:
    """Stage 1: sampling checks, warm-up, segments and MVs that never move.

    Returns
    -------
    Prepared
        The segments left after the warm-up, the MVs that never move, the dead CVs and the
        notes for the report.

    Raises
    ------
    DataError
        On a sampling interval other than the model's, a non-finite value, or no segment
        longer than the warm-up.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.models import wood_berry
    >>> record = mpmkit.simulate(wood_berry(), hours=8, seed=0)
    >>> len(prepare_record(record, PMRSettings()).segments)
    1
    """
    model = record.model
    _check_sampling(record)
    ts = model.sample_time
    notes: list[str] = []
    warmup = settings.warmup
    if warmup is None:
        # only a record's first segment starts at rest: one after a gap starts wherever
        # the loop was
        if record.starts_at_rest and len(record.segment_slices()) == 1:
            warmup = 0.0
        else:
            taus = [e.time_constant for _, _, e in model.G if e is not None and e.alpha > 0]
            finite = [t for t in taus if t * 10 < record.n_samples * ts]
            warmup = min(3 * max(finite, default=0.0), 0.1 * record.n_samples * ts)
            if warmup > 0:
                notes.append(
                    f"{_not_at_rest(record)}: the first {warmup:.4g} "
                    f"{model.time_unit} ({round(warmup / ts)} samples) of each of its "
                    f"{len(record.segment_slices())} segment(s) are a warm-up, left out"
                )
    skip = round(warmup / ts)
    segments = [s for s in record.segment_slices() if (s.stop - (s.start or 0)) > skip]
    segments = [slice(s.start or 0, s.stop) for s in segments]
    if not segments:
        raise DataError(f"no segment is longer than the warm-up of {skip} samples")
    u = np.concatenate([record.u[s][skip:] for s in segments])
    still = [j for j, v in enumerate(model.inputs) if never_moves(u[:, j], v.range)]
    for j in still:
        notes.append(f"MV {model.inputs[j].name} never moves: its channels are inconclusive")
    y = np.concatenate([record.y[s][skip:] for s in segments])
    dead = tuple(i for i, v in enumerate(model.outputs) if np.std(y[:, i]) <= 1e-12 * v.range)
    for i in dead:
        notes.append(
            f"CV {model.outputs[i].name} never changes over the record (a dead sensor, or a "
            "constant in the export): its row is inconclusive"
        )
    return Prepared(record, segments, skip, still, notes, dead)


def _not_at_rest(record: Record) -> str:
    if record.starts_at_rest:
        return "the record's segments after its first do not start at rest"
    return "the record does not say it starts at rest"


def row_columns(prep: Prepared, i: int) -> list[int]:
    """The MV columns row ``i`` is fitted on: its channels whose MV moves (none for a CV
    that never changes).

    Returns
    -------
    list of int
        MV indices.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.models import wood_berry
    >>> record = mpmkit.simulate(wood_berry(), hours=8, seed=0)
    >>> row_columns(prepare_record(record, PMRSettings()), 0)
    [0, 1]
    """
    G = prep.model.G
    if i in prep.dead:
        return []
    return [j for j in range(G.shape[1]) if G[i, j] is not None and j not in prep.still]


def still_fits(prep: Prepared, i: int, fits: list[ChannelFit | None]) -> None:
    """Put into ``fits`` (row ``i``'s, by MV) the channels that have no estimate: an MV
    that never moves, a CV that never changes.

    Returns
    -------
    None
        ``fits`` is filled in place.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.models import wood_berry
    >>> record = mpmkit.simulate(wood_berry(), hours=8, seed=0)
    >>> fits = [None, None]
    >>> still_fits(prepare_record(record, PMRSettings()), 0, fits)
    >>> fits
    [None, None]
    """
    for j in prep.still:
        if prep.model.G[i, j] is not None:
            fits[j] = inconclusive_fit(False, "MV never moves")
    if i in prep.dead:
        for j in range(prep.model.G.shape[1]):
            if prep.model.G[i, j] is not None and fits[j] is None:
                fits[j] = inconclusive_fit(False, "CV never changes")
