"""From a table as a historian exports it to a validated `Record` on the model's time grid."""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import replace

import numpy as np
import pandas as pd
import pyarrow as pa

from mpmkit.data._columns import _named_columns, _without_units_row, unused_columns
from mpmkit.data._record import SETPOINT_SUFFIX, Record
from mpmkit.data._table import (
    DataWarning,
    HistorianSettings,
    RowLabels,
    TableSource,
    _variable,
)
from mpmkit.data._time_axis import (
    UNIT_AVERAGING,
    _averaging_error,
    _block_factor,
    _check_order,
    _sampling,
    _time_hint,
    _time_values,
)
from mpmkit.errors import DataError
from mpmkit.limits import FAR_FROM_OP
from mpmkit.models import TIME_UNITS, ProcessModel

__all__ = [
    "TIME_UNITS",
    "DataWarning",
    "HistorianSettings",
    "RowLabels",
    "TableSource",
    "to_record",
    "unused_columns",
]


#: A value farther than this many CV/MV ranges from the operating point is refused.
_IMPLAUSIBLE = 1e6


def _numeric(
    df: pd.DataFrame,
    cols: list[str],
    where: str,
    model: ProcessModel,
    tags: dict[str, str],
    row: RowLabels,
    out: np.ndarray | None = None,
    missing: tuple[str, ...] = (),
) -> np.ndarray:
    """Columns ``cols`` as float64; a non-numeric, boolean, empty or implausible column is an
    error naming the column as the file names it (``tags``: model name → file tag). Cells
    holding one of ``missing`` (a historian's status text, ``Bad``, ``I/O Timeout``; case
    and surrounding spaces ignored) are missing values, with a warning counting them."""
    out = np.empty((len(df), len(cols))) if out is None else out
    for n, c in enumerate(cols):
        label = f"column {tags[c]!r} ({c})" if c in tags else f"column {c!r}"
        values = _column_values(df[c], label, where, row, missing)
        finite = np.isfinite(values)
        if not finite.any():
            raise DataError(f"{where}: {label} has no values (all {len(values)} rows empty)")
        var = _variable(model, c)
        if var is not None:
            off = np.abs(np.where(finite, values, var.op) - var.op) > _IMPLAUSIBLE * var.range
            if off.any():
                k = int(np.flatnonzero(off)[0])
                raise DataError(
                    f"{where}: {label}, {row(k)}: value {values[k]:g} is not a plausible "
                    f"{var.label} (limits [{var.low:g}, {var.high:g}]); a historian's error "
                    "code? Blank it out to make it a gap"
                )
            _check_level(values[finite], var, label, where)
        out[:, n] = values
    return out


def _column_values(
    col: pd.Series, label: str, where: str, row: RowLabels, missing: tuple[str, ...]
) -> np.ndarray:
    """One column as float64: ``missing`` texts are gaps (said), any other text an error."""
    if pd.api.types.is_bool_dtype(col) or (
        col.dtype == object and col.map(lambda v: isinstance(v, bool | np.bool_)).any()
    ):
        raise DataError(f"{where}: {label} holds true/false values, not measurements")
    values = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
    bad = np.flatnonzero(np.isnan(values) & col.notna().to_numpy())
    if bad.size and missing:
        text = col.iloc[bad].astype(str).str.strip().str.casefold()
        status = text.isin({m.strip().casefold() for m in missing}).to_numpy()
        if status.any():
            found = ", ".join(repr(v) for v in dict.fromkeys(col.iloc[bad[status]]))
            warnings.warn(
                f"{where}: {label}: {int(status.sum())} cell(s) {found} read as missing "
                f"(gaps), the first at {row(bad[status][0])}",
                DataWarning,
                5,
            )
        bad = bad[~status]
    if bad.size:
        text = str(col.iloc[bad[0]]).strip()
        if re.fullmatch(r"[-+]?[\d.,]*\d[\d.,]*(?:[eE][-+]?\d+)?", text):
            hint = (
                " (a decimal comma or a thousands separator: export with '.' as the "
                "decimal mark and no separators)"
            )
        elif missing:
            hint = ""
        else:
            hint = " (--missing TEXT reads a historian's status text as a gap)"
        raise DataError(
            f"{where}: {label}, {row(bad[0])}: non-numeric value {col.iloc[bad[0]]!r}{hint}"
        )
    return values


#: A median within this share of the range of a limit sits at the limit (noise about a
#: set-point held there puts half the samples just beyond it).
AT_LIMIT = 0.05


def _limit_at(med: float, var) -> str | None:
    """``"high limit 9.5"`` (or low) when ``med`` lies within `AT_LIMIT` of the range of
    that limit, inside or out; else None."""
    for name, value in (("low", var.low), ("high", var.high)):
        if abs(med - value) <= AT_LIMIT * var.range:
            return f"{name} limit {value:g}"
    return None


def _check_level(values: np.ndarray, var, label: str, where: str) -> None:
    """A column whose typical value lies far outside its variable's limits was logged in
    another unit (a pressure in bar against a model in kPa) or belongs to another tag.
    Fitted as it is, it gives a wrong gain with a narrow interval. An error when its
    median lies outside the limits and either 10× or more from the operating point, or
    more than a range beyond the limits and half the operating point away from it; else a
    warning (CV limits are soft: a CV may run outside them)."""
    med = float(np.median(values))
    limit = _limit_at(med, var)
    if limit is not None:  # held at a limit (a set-point step to it): operation, not a unit
        if abs(med - var.op) > FAR_FROM_OP * var.range:
            warnings.warn(
                f"{where}: {label}: median {med:g} sits at its {limit} {var.unit}, "
                f"{abs(med - var.op) / var.range:.0%} of its range from the operating point "
                f"{var.op:g}: the diagnosis takes the model to hold there",
                DataWarning,
                5,
            )
        return
    if var.low <= med <= var.high:
        if abs(med - var.op) > FAR_FROM_OP * var.range:
            warnings.warn(
                f"{where}: {label}: median {med:g} lies {abs(med - var.op) / var.range:.0%} "
                f"of its range from the operating point {var.op:g} {var.unit}: another unit "
                "(L/s against m³/h), or a model linearised elsewhere? The diagnosis takes "
                "the data as they are",
                DataWarning,
                5,
            )
        return
    where_ = f"{where}: {label}: median {med:g} lies outside the limits [{var.low:g}, "
    where_ += f"{var.high:g}] {var.unit} (operating point {var.op:g})"
    # another unit moves it by a factor (%, fraction; kPa, bar; kg/h, t/h: 10× or more;
    # °C, °F: far beyond the range): CV limits are soft, and a CV may run outside them
    ratio = abs(med / var.op) if var.op != 0 else math.inf
    # at an operating point of 0 (deviation variables) a factor says nothing: only the
    # distance beyond the limits does
    scaled = var.op != 0 and not 0.1 <= ratio <= 10
    beyond = min(abs(med - var.low), abs(med - var.high)) > var.range
    far = beyond and abs(med - var.op) > 0.5 * abs(var.op)
    if not (scaled or far):
        factor = f" ({ratio:.3g}× the operating point)" if var.op != 0 else ""
        warnings.warn(
            f"{where_}: logged in another unit than the model's {var.unit}{factor}, or is "
            "the model's operating range wrong?",
            DataWarning,
            5,
        )
        return
    raise DataError(
        f"{where_}: logged in another unit than the model's {var.unit}, or another tag? "
        "Convert the column, or correct the model's limits"
    )


#: A CV that repeats its value exactly for this many model samples, where it otherwise
#: changes at almost every sample, is stuck (`_held_rows`).
STUCK_SAMPLES = 10
#: ... "almost every sample": at most this share of its steps repeat outside the holds.
LIVE_REPEATS = 0.01
#: ... and "a few": more holds than this (or holds over half the record) are the signal's
#: own way of being sampled (an analyser, a compressed export), left alone.
STUCK_HOLDS = 3


def _held_rows(x: np.ndarray, run: int) -> np.ndarray | None:
    """Rows of ``x`` inside runs of at least ``run`` exactly equal values (not the one the
    record starts with), after each run's first row, when ``x`` is a live measurement
    (elsewhere at most `LIVE_REPEATS` of its steps repeat): noise-free, quantised or
    sample-and-hold signals repeat too often to tell a stuck sensor from their own steps,
    and are left alone. None when none."""
    if x.size < run + 1:
        return None
    same = x[1:] == x[:-1]
    if not same.any():
        return None
    # run starts and lengths of consecutive repeats
    edges = np.diff(np.r_[0, same.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    long = (stops - starts) >= run - 1
    # a record that starts at rest (a step test's lead, the simulator's) holds its first
    # value: that is no hold
    rest = long & (starts == 0)
    long &= starts > 0
    if not long.any():
        return None
    spent = (stops - starts)[long | rest].sum()
    elsewhere, steps = same.sum() - spent, same.size - spent
    if steps <= 0 or elsewhere > LIVE_REPEATS * steps:
        return None
    # an analyser that samples and holds, or an export compressed by a dead band, holds
    # its value again and again: a stuck sensor is a few long holds in a live signal
    if long.sum() > STUCK_HOLDS or (stops - starts)[long].sum() > 0.5 * same.size:
        return None
    held = np.zeros(x.size, dtype=bool)
    for a, b in zip(starts[long], stops[long], strict=True):
        held[a + 1 : b + 1] = True
    return held


def _pieces(ok: np.ndarray, is_gap: np.ndarray) -> list[tuple[int, int]]:
    """(first, stop) rows of the maximal runs of finite rows with no time gap between them."""
    cut = np.r_[True, is_gap]
    first = ok & (cut | np.r_[True, ~ok[:-1]])
    last = ok & (np.r_[is_gap, True] | np.r_[~ok[1:], True])
    stops = (np.flatnonzero(last) + 1).tolist()
    return list(zip(np.flatnonzero(first).tolist(), stops, strict=True))


def _resample(
    pieces: list[tuple[int, int]], values: np.ndarray, t: np.ndarray, factor: int, ts: float
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Block means of every piece on the model's grid, into one array each: (times,
    values, segment starts). A record that needs no change is returned without a copy."""
    sizes = [(stop - first) // factor for first, stop in pieces]
    n_total = sum(sizes)
    if factor == 1 and len(pieces) == 1 and pieces[0] == (0, values.shape[0]):
        return t[0] + np.arange(n_total) * ts, values, [0]
    times = np.empty(n_total)
    out = np.empty((n_total, values.shape[1]))
    starts, at = [], 0
    for (first, _), m in zip(pieces, sizes, strict=True):
        if m < 1:
            continue
        starts.append(at)
        times[at : at + m] = t[first] + np.arange(m) * ts
        for k in range(values.shape[1]):  # a column at a time: reshapes of a view, no copy
            out[at : at + m, k] = values[first : first + m * factor, k].reshape(m, factor).mean(1)
        at += m
    return times, out, starts


def _signal_columns(df: pd.DataFrame, model: ProcessModel, where: str) -> list[str]:
    """The MVs, the CVs and the set-points when any CV has one (a CV without one gets a
    constant column at its operating point, with a warning)."""
    sp_cols = [c + SETPOINT_SUFFIX for c in model.output_names]
    cols = [*model.input_names, *model.output_names]
    if all(c in df.columns for c in sp_cols):
        return cols + sp_cols
    if any(c in df.columns for c in sp_cols):
        # a CV held within its limits (more CVs than MVs) has no set-point: its set-point
        # is its operating point, constant, and the others are used
        lack = [v for v in model.outputs if v.name + SETPOINT_SUFFIX not in df.columns]
        for v in lack:
            df[v.name + SETPOINT_SUFFIX] = float(v.op)
        warnings.warn(
            f"{where}: no set-point column for {', '.join(v.name for v in lack)}: taken as "
            "constant at the operating point (a CV held within its limits has none); the "
            "other set-points are used",
            DataWarning,
            stacklevel=4,
        )
        return cols + sp_cols
    return cols


def _stuck_cvs(y: np.ndarray, model, tags: dict, dt: float, row: RowLabels, notes: list):
    """Rows where a CV is stuck (`_held_rows` over `STUCK_SAMPLES` model samples), each
    CV's hold said in ``notes``."""
    run = max(2, round(STUCK_SAMPLES * model.sample_time / dt))
    out = np.zeros(y.shape[0], dtype=bool)
    for k, v in enumerate(model.outputs):
        held = _held_rows(y[:, k], run)
        if held is not None:
            tag = f"{tags[v.name]!r} ({v.name})" if v.name in tags else repr(v.name)
            first = int(np.flatnonzero(held)[0])
            holds = int(np.sum(np.diff(np.r_[0, held.astype(np.int8)]) == 1))
            what = (
                f"holds one value ({y[first, k]:g})"
                if holds == 1
                else (f"holds its value in {holds} stretches (the first at {y[first, k]:g})")
            )
            notes.append(
                f"column {tag} {what} for {int(held.sum())} row(s) from {row(first)} while "
                "it changes every sample elsewhere: a stuck sensor or a historian's hold, "
                "treated as a gap"
            )
            out |= held
    return out


def to_record(
    df: pd.DataFrame,
    model: ProcessModel,
    meta: dict,
    settings: HistorianSettings,
    source: TableSource,
    consume: bool = False,
) -> Record:
    """Validate, split at gaps and resample a table into a `Record` (see `read_record`).

    ``df`` is the table as the historian exported it (tags as column names), read as
    ``settings`` say; ``source`` names it in messages; with ``consume`` each column is
    dropped from ``df`` once converted (a year of 3-s data: 75 MB a column).

    Returns
    -------
    Record
        The data on the model's time grid, split into segments at gaps, with ``meta``.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> from mpmkit.models import mill
    >>> m = mill()
    >>> t = np.arange(200) * m.sample_time
    >>> table = {"time": t} | {v.name: v.op + 0.01 * v.range * np.sin(t * (k + 1))
    ...                        for k, v in enumerate((*m.inputs, *m.outputs))}
    >>> rec = to_record(pd.DataFrame(table), m, {}, HistorianSettings(), TableSource("x"))
    >>> rec.u.shape, rec.y.shape, rec.segments
    ((200, 3), (200, 3), (0,))
    """
    df = _named_columns(df, model, settings, source, consume)
    where, time_column = source.where, settings.time_column
    tags = {name: tag for tag, name in settings.columns.items() if name in df.columns}
    df, row = _without_units_row(df, time_column, model, tags, where, source.row)
    hint = _time_hint(df, time_column, settings.time_unit, model)
    t = _time_values(df[time_column], settings.time_unit or model.time_unit, model, where, row)
    _check_order(t, where, row, model.time_unit)
    cols = _signal_columns(df, model, where)
    # the one float64 copy of the data, column-major: a column written touches only its
    # own pages while the table's column it replaces is freed
    values = np.empty((len(df), len(cols)), order="F")
    for k, c in enumerate(cols):
        out = values[:, k : k + 1]
        _numeric(df, [c], where, model, tags, row, out=out, missing=settings.missing)
        if consume:  # the table's column is no longer needed: free it before the next
            del df[c]
            pa.default_memory_pool().release_unused()
    del df
    grid = _on_grid(values, t, model, settings.tolerance, replace(source, row=row), tags, hint)
    times, V, starts, notes = grid
    for note in notes:
        warnings.warn(f"{where}: {note}", DataWarning, stacklevel=3)
    meta = {**meta, "data_notes": notes} if notes else meta
    nu, ny = len(model.inputs), len(model.outputs)
    u, y, r = V[:, :nu], V[:, nu : nu + ny], (V[:, nu + ny :] if V.shape[1] > nu + ny else None)
    return Record(time=times, u=u, y=y, r=r, model=model, meta=meta, segments=tuple(starts))


def _on_grid(values, t, model, tolerance: float, source: TableSource, tags: dict, hint: str):
    """(times, values, segment starts, notes): the rows split at gaps (missing values,
    stuck CVs, jumps in time) and averaged onto the model's sample time."""
    where, row = source.where, source.row
    dt, is_gap = _sampling(t, model, where, tolerance, row)
    bad_rows = ~np.all(np.isfinite(values), axis=1)
    notes = []
    if bad_rows.any():
        k = int(np.flatnonzero(bad_rows)[0])
        notes.append(
            f"{int(bad_rows.sum())} row(s) with missing or non-finite values (first: "
            f"{row(k)}) are gaps: the record is split there"
        )
    nu, ny = len(model.inputs), len(model.outputs)
    bad_rows |= _stuck_cvs(values[:, nu : nu + ny], model, tags, dt, row, notes)
    factor = _block_factor(dt, model, where, tolerance, hint)
    if hint and factor >= UNIT_AVERAGING:
        raise DataError(_averaging_error(dt, factor, model, where))
    if factor > 1:
        notes.append(f"averaged blocks of {factor} samples onto the model's sample time{hint}")
    pieces = _pieces(~bad_rows, is_gap)
    times, V, starts = _resample(pieces, values, t, factor, model.sample_time)
    if not starts:
        raise DataError(f"{where}: no usable rows of data")
    if is_gap.any():
        notes.append(f"{int(is_gap.sum())} jump(s) in time split the record")
    if len(starts) > 1:
        short = len(pieces) - len(starts)
        notes.append(
            f"the record is used as {len(starts)} segments"
            + (f" ({short} piece(s) shorter than one sample dropped)" if short else "")
        )
    return times, V, starts, notes
