"""From a table as a historian exports it to a validated `Record` on the model's time grid."""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pyarrow as pa

from mpmkit.data._record import SETPOINT_SUFFIX, Record
from mpmkit.errors import DataError, NoDataYet
from mpmkit.limits import FAR_FROM_OP
from mpmkit.models import TIME_UNITS, ProcessModel

__all__ = ["TIME_UNITS", "DataWarning", "RowLabels", "to_record", "unused_columns"]


#: A jump in time larger than this many sample intervals is a gap.
_GAP_FACTOR = 1.5
#: A value farther than this many CV/MV ranges from the operating point is refused.
_IMPLAUSIBLE = 1e6


class DataWarning(UserWarning):
    """Data that were used with a change: gaps split, rows dropped, resampled."""


def _unit_factor(unit: str, to: str, where: str) -> float:
    if unit not in TIME_UNITS or to not in TIME_UNITS:
        bad = unit if unit not in TIME_UNITS else to
        raise DataError(f"{where}: unknown time unit {bad!r} (use {', '.join(TIME_UNITS)})")
    return TIME_UNITS[unit] / TIME_UNITS[to]


@dataclass(frozen=True)
class RowLabels:
    """How the file numbers data row k (0-based): ``line N`` of a CSV, counting the
    header and the metadata line (``first_line``: the line of row 0), else ``row N``."""

    first_line: int | None = None
    #: the CSV itself: blank lines, which the reader skips, are counted (only when a
    #: message needs a line, so a clean file is never read twice)
    path: object = None

    def __call__(self, k: int) -> str:
        k = int(k)
        if not self.first_line:
            return f"row {k + 1}"
        if self.path is None:
            return f"line {self.first_line + k}"
        with open(self.path, encoding="utf-8-sig", errors="replace") as fh:
            seen = -1
            for n, text in enumerate(fh, start=1):
                if n >= self.first_line and text.strip():
                    seen += 1
                    if seen == k:
                        return f"line {n}"
        return f"line {self.first_line + k}"


def _parse_stamps(col: pd.Series, where: str, row: RowLabels) -> pd.Series:
    """Timestamps from text: any ISO-like form; offsets (``+01:00``) may change inside the
    column, as they do across a daylight-saving change (time is then taken in UTC)."""
    text = col.astype(str).str.strip()
    has_offset = text.str.contains(r"(?:[+-]\d\d:?\d\d|Z)$", regex=True)
    try:
        if has_offset.any() and not has_offset.all():
            k = int(np.flatnonzero(~has_offset.to_numpy())[0])
            raise DataError(
                f"{where}: time column, {row(k)}: {col.iloc[k]!r} has no UTC offset while "
                "other timestamps have one; export all with offsets, or all in one zone"
            )
        utc = bool(has_offset.any())
        first = _day_first(text, where, utc)
        return pd.to_datetime(text, format="mixed", utc=utc, dayfirst=first)
    except (ValueError, TypeError, OverflowError) as exc:
        if isinstance(exc, DataError):
            raise
        bad = np.flatnonzero(
            pd.to_datetime(text, errors="coerce", format="mixed", utc=True).isna()
        )
        k = int(bad[0]) if bad.size else 0
        raise DataError(
            f"{where}: time column, {row(k)}: {col.iloc[k]!r} is neither a number nor a timestamp"
        ) from None


def _day_first(text: pd.Series, where: str, utc: bool = False) -> bool:
    """Whether numeric dates (03/02/2024) put the day first. A field above 12 says which;
    when none does, the reading whose time runs forward at the steadiest pace (month
    first turns each new day of day-first dates into a jump of a month), and a day-first
    reading of such dates is said. A file that has both is an error."""
    m = text.str.extract(r"^(\d{1,2})[/.-](\d{1,2})[/.-]\d{2,4}\b")
    if m.isna().any().any():
        return False
    a, b = m[0].astype(int).to_numpy(), m[1].astype(int).to_numpy()
    if (a > 12).any() and (b > 12).any():
        raise DataError(
            f"{where}: time column: dates such as {text.iloc[int(np.argmax(a > 12))]!r} put "
            f"the day first and others such as {text.iloc[int(np.argmax(b > 12))]!r} the "
            "month: export them in one form (ISO 8601, 2024-03-02 05:59:00, is unambiguous)"
        )
    if (a > 12).any() or (b > 12).any() or (a == b).all():
        return bool((a > 12).any())

    def uneven(dayfirst: bool) -> tuple[int, int]:
        t = pd.to_datetime(text, format="mixed", dayfirst=dayfirst, errors="coerce", utc=utc)
        step = np.diff(pd.DatetimeIndex(t).asi8)
        med = np.median(step) if step.size else 0
        return int((step < 0).sum()), int((step > 1.5 * med).sum())

    month, day = uneven(False), uneven(True)
    if day < month:
        what = [f"run backwards {month[0]} time(s)"] if month[0] else []
        what += [f"jump {month[1]} time(s)"] if month[1] else []
        warnings.warn(
            f"{where}: time column: dates such as {text.iloc[0]!r} read day first "
            f"(DD/MM/YYYY): read month first, the time would {' and '.join(what)}",
            DataWarning,
            stacklevel=6,
        )
        return True
    return False


def _numbers_with_a_bad_cell(col: pd.Series, where: str, row: RowLabels) -> None:
    """A time column of numbers but for a few cells names its first bad cell (read as
    timestamps, the whole column would fail at its first number instead)."""
    numbers = pd.to_numeric(col, errors="coerce")
    given = col.notna().to_numpy()
    bad = np.flatnonzero(numbers.isna().to_numpy() & given)
    if bad.size and bad.size < 0.5 * max(int(given.sum()), 1):
        k = int(bad[0])
        raise DataError(
            f"{where}: time column, {row(k)}: {col.iloc[k]!r} is not a number (the column's "
            f"other values are; {bad.size} such cell{'s' if bad.size > 1 else ''})"
        )


def _time_values(
    col: pd.Series, unit: str, model: ProcessModel, where: str, row: RowLabels
) -> np.ndarray:
    """Time in the model's unit: timestamps relative to the first, or numbers in ``unit``."""
    if pd.api.types.is_datetime64_any_dtype(col):
        stamps = pd.to_datetime(col)
    elif pd.api.types.is_numeric_dtype(col):
        values = col.to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise DataError(
                f"{where}: time column, {row(bad[0])}: value {values[bad[0]]} is not finite"
            )
        return values * _unit_factor(unit, model.time_unit, where)
    else:
        _numbers_with_a_bad_cell(col, where, row)
        stamps = _parse_stamps(col, where, row)
    if stamps.isna().any():
        k = int(np.flatnonzero(stamps.isna().to_numpy())[0])
        raise DataError(f"{where}: time column, {row(k)}: missing timestamp")
    seconds = (stamps - stamps.iloc[0]).dt.total_seconds().to_numpy()
    return seconds * _unit_factor("s", model.time_unit, where)


def _named_columns(
    df: pd.DataFrame,
    model: ProcessModel,
    where: str,
    columns: dict[str, str],
    time_column: str,
    inplace: bool = False,
    header: list[str] | None = None,
    unmapped: dict[str, str] | None = None,
) -> pd.DataFrame:
    """``df`` with tags renamed to model names; every model variable and time present
    (``inplace``: renamed in place, so that dropping a column of the result frees it;
    ``header``: the file's columns, named when some are missing; ``unmapped``: model name →
    a default map's tag the file lacks, said with its name)."""
    variables = {*model.input_names, *model.output_names}
    variables |= {c + SETPOINT_SUFFIX for c in model.output_names}
    if time_column in variables:
        raise DataError(
            f"{where}: the time column {time_column!r} is also a variable of model "
            f"{model.name}: name the file's time column with --time-column",
            parameter="time_column",
        )
    for tag, name in columns.items():
        if name not in variables:
            raise DataError(
                f"column map {tag}={name}: {name!r} is not a variable of model {model.name} "
                f"(variables: {', '.join(sorted(variables))})",
                parameter="columns",
            )
    absent = [tag for tag in columns if tag not in df.columns]
    for tag in absent:
        name = columns[tag]
        warnings.warn(
            f"{where}: mapped tag {tag!r} is not in the file"
            + (f"; its column {name!r} is used" if name in df.columns else f" (for {name})"),
            DataWarning,
            stacklevel=4,
        )
    if columns:
        names = {tag: name for tag, name in columns.items() if tag in df.columns}
        clash = [(t, n) for t, n in names.items() if n in df.columns and n != t]
        if clash:
            t, n = clash[0]
            raise DataError(
                f"{where}: the file has a column {n!r} and a column {t!r} that the tag map "
                f"(--column or the model file's [columns]) maps to {n!r}: drop one, or map "
                "the other tag elsewhere"
            )
        if inplace:  # the labels replaced, the columns themselves not copied
            df.columns = [names.get(c, c) for c in df.columns]
        else:
            df = df.rename(columns=names)
    dup = df.columns[df.columns.duplicated()].tolist()
    if dup:
        raise DataError(f"{where}: column(s) {', '.join(map(str, dup))} appear twice")
    if time_column not in df.columns:
        raise DataError(
            f"{where}: missing time column {time_column!r} (columns: {_listed(df.columns, 12)})",
            parameter="time_column",
        )
    needed = [*model.input_names, *model.output_names]
    missing = [c for c in needed if c not in df.columns]
    if missing:
        mapped = {**(unmapped or {}), **{name: tag for tag, name in columns.items()}}
        missing = [
            f"{c} (mapped from {mapped[c]!r}, which the file does not have)" if c in mapped else c
            for c in missing
        ]
        hint = "; map tags with [columns] in the model file or the columns map (--column TAG=NAME)"
        raise DataError(  # no parameter: no flag was wrong, the file lacks a column
            f"{where}: missing column(s) {', '.join(missing)} of model {model.name}{hint} "
            f"(the file's columns: {_listed(header if header is not None else df.columns)})"
        )
    return df


def unused_columns(
    header: list[str], columns: dict[str, str], time_column: str, model: ProcessModel, where: str
) -> None:
    """Warn when the record will have no set-points for every CV while the file has
    columns nothing reads (an unmapped ``TI-101.SP``): the spectral estimate and the
    gates need them, and a silent drop changes verdicts. ``columns``: tag → model name."""
    names = {*model.input_names, *model.output_names}
    sp = [c + SETPOINT_SUFFIX for c in model.output_names]
    present = {h for h in header if h in names or h in sp}
    present |= {columns[h] for h in header if h in columns}
    if all(c in present for c in sp):
        return
    used = {time_column, *columns, *names, *sp}
    unused = [str(c) for c in header if c not in used]
    if unused:
        warnings.warn(
            f"{where}: no set-point column for every CV ({', '.join(sp)}), and the file's "
            f"column(s) {_listed(unused)} are not used: if some are set-points, map them "
            f"(--column TAG={sp[0]}, or [columns] in the model file)",
            DataWarning,
            stacklevel=3,
        )


def _listed(names, most: int = 8) -> str:
    names = [str(c) for c in names]
    more = f" and {len(names) - most} more" if len(names) > most else ""
    return ", ".join(names[:most]) + more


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
        col = df[c]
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
                    4,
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


def _check_order(t: np.ndarray, where: str, row: RowLabels, unit: str) -> None:
    dt_all = np.diff(t)
    same = np.flatnonzero(dt_all == 0)
    if same.size:
        raise DataError(f"{where}: duplicate timestamp at {row(same[0] + 1)}")
    back = np.flatnonzero(dt_all < 0)
    if back.size:
        k = int(back[0])
        raise DataError(
            f"{where}: time decreases at {row(k + 1)}, by {-dt_all[k]:g} {unit} from the "
            "row before (local times across a clock change set back? export them with UTC "
            "offsets, or in UTC)"
        )


def _sampling(
    t: np.ndarray, model: ProcessModel, where: str, tolerance: float, row: RowLabels
) -> tuple[float, np.ndarray]:
    """(usual sample interval, gap mask of the steps); raises on unusable sampling."""
    dt_all = np.diff(t)
    # sample interval: the median of the steps; steps far above it are gaps
    if t.size < 2:
        raise NoDataYet(f"{where}: fewer than 2 rows of data")
    dt = float(np.median(dt_all))
    is_gap = dt_all > _GAP_FACTOR * dt
    off = np.flatnonzero(~is_gap & (np.abs(dt_all - dt) > tolerance * dt))
    if off.size:
        k = off[0]
        raise DataError(
            f"{where}: non-uniform sampling at {row(k + 1)}: interval {dt_all[k]:.6g} "
            f"{model.time_unit} differs from the usual {dt:.6g} by more than {tolerance:.0%}"
        )
    return dt, is_gap


def _block_factor(
    dt: float, model: ProcessModel, where: str, tolerance: float, hint: str = ""
) -> int:
    """How many data samples make one sample of the model (``hint``: said with an error)."""
    ts = model.sample_time
    ratio = ts / dt
    if ratio < 1 - tolerance:
        raise DataError(
            f"{where}: data are sampled every {dt:.6g} {model.time_unit}, slower than the "
            f"model's sample time {ts:.6g} {model.time_unit}; use a model with a longer "
            f"sample time{hint}"
        )
    factor = round(ratio)
    if abs(ratio - factor) > tolerance * max(factor, 1):
        raise DataError(
            f"{where}: the model's sample time {ts:.6g} {model.time_unit} is not a whole "
            f"multiple of the data's {dt:.6g} {model.time_unit}{hint}"
        )
    return factor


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


#: At most this many text rows under a header are taken as its units and descriptions.
MAX_UNIT_ROWS = 3


def _without_units_row(df, time_column: str, model, tags: dict, where: str, row):
    """The table without the units (or description) rows under the header that PI and
    IP.21 exports write: up to `MAX_UNIT_ROWS` first rows whose time cells are no time
    and whose signal cells hold no number, before a row whose time is one. They are
    dropped with a warning that sets the file's units (the last such row) beside the
    model's; rows are then numbered as the file numbers them."""
    signals = [c for c in df.columns if c != time_column]

    def is_time(v) -> bool:
        if isinstance(v, int | float | np.number) and not isinstance(v, bool):
            return bool(np.isfinite(v))
        text = str(v).strip()
        if not text or text.lower() == "nan":
            return False
        try:
            float(text)
            return True
        except ValueError:
            return not pd.isna(pd.to_datetime(text, errors="coerce", format="mixed"))

    # the first data row: within the first few, and every row before it text only
    n = next((k for k in range(min(MAX_UNIT_ROWS + 1, len(df) - 1))
              if is_time(df[time_column].iloc[k])), 0)  # fmt: skip
    if n == 0 or pd.to_numeric(df[signals].iloc[:n].stack(), errors="coerce").notna().any():
        return df, row
    last = df.iloc[n - 1]
    units = ", ".join(
        f"{tags.get(c, c)} {str(last[c]).strip()!r}"
        + (f" (model: {v.unit})" if (v := _variable(model, c)) is not None else "")
        for c in signals
    )
    warnings.warn(
        f"{where}: "
        + (
            f"{row(0)} to {row(n - 1)} hold no data and are"
            if n > 1
            else f"{row(0)} holds no data and is"
        )
        + " skipped (units or description rows under the header). The file's units "
        f"beside the model's: {units}",
        DataWarning,
        5,
    )
    df = df.iloc[n:].reset_index(drop=True)
    for c in df.columns:  # the text row made them text: numbers again where they are
        if df[c].dtype == object:
            as_num = pd.to_numeric(df[c], errors="coerce")
            if as_num.notna().sum() == df[c].notna().sum():
                df[c] = as_num
    return df, lambda k: row(k + n)


def _variable(model, column: str):
    """The model variable a column (or its set-point) names, or None."""
    name = column.removesuffix(SETPOINT_SUFFIX)
    for v in (*model.inputs, *model.outputs):
        if v.name == name:
            return v
    return None


#: Numbers in a time column given no unit that would average this many rows into one
#: model sample are in another unit (hours read as minutes: 60), not faster data.
UNIT_AVERAGING = 30


def _averaging_error(dt: float, factor: int, model: ProcessModel, where: str) -> str:
    """The error for a numeric time column that, read in the model's unit, would average
    ``factor`` rows into each sample: which ``--time-unit`` would make one row a sample."""
    unit, ts = model.time_unit, model.sample_time
    # read in unit u, the rows would be dt·(u/unit) apart in the model's unit
    fits = [u for u in TIME_UNITS if abs(dt * TIME_UNITS[u] / TIME_UNITS[unit] - ts) <= 0.01 * ts]
    guess = f" (--time-unit {fits[0]} would make them about one model sample each)" if fits else ""
    return (
        f"{where}: the numbers in the time column, read in the model's unit ({unit}), put "
        f"the rows {dt:.6g} {unit} apart, so {factor} of them would be averaged into each "
        f"{ts:g}-{unit} model sample: the file most likely counts in another unit; give it "
        f"with --time-unit{guess}"
    )


def _time_hint(df: pd.DataFrame, time_column: str, time_unit: str | None, model) -> str:
    """How a numeric time column given no unit is read, said with what depends on it."""
    if time_unit is not None or not pd.api.types.is_numeric_dtype(df[time_column]):
        return ""
    return (
        f" (the numbers in time column {time_column!r} are read in {model.time_unit}, "
        "the model's time unit; if the file counts in another, give it: --time-unit)"
    )


def to_record(
    df: pd.DataFrame,
    model: ProcessModel,
    meta: dict,
    where: str,
    columns: dict[str, str],
    time_column: str,
    time_unit: str | None,
    tolerance: float,
    row: RowLabels | None = None,
    consume: bool = False,
    header: list[str] | None = None,
    unmapped: dict[str, str] | None = None,
    missing: tuple[str, ...] = (),
) -> Record:
    """Validate, split at gaps and resample a table into a `Record` (see `read_record`).

    ``row`` numbers the rows in messages as the file does (default ``row N``); with
    ``consume`` each column is dropped from the caller's table once converted (a year of
    3-s data: 75 MB a column); ``header``, ``unmapped``: for messages (`_named_columns`)."""
    row = row or RowLabels()
    df = _named_columns(df, model, where, columns, time_column, consume, header, unmapped)
    tags = {name: tag for tag, name in columns.items() if name in df.columns}
    df, row = _without_units_row(df, time_column, model, tags, where, row)
    hint = _time_hint(df, time_column, time_unit, model)
    t = _time_values(df[time_column], time_unit or model.time_unit, model, where, row)
    _check_order(t, where, row, model.time_unit)
    cols = _signal_columns(df, model, where)
    # the one float64 copy of the data, column-major: a column written touches only its
    # own pages while the table's column it replaces is freed
    values = np.empty((len(df), len(cols)), order="F")
    for k, c in enumerate(cols):
        _numeric(df, [c], where, model, tags, row, out=values[:, k : k + 1], missing=missing)
        if consume:  # the table's column is no longer needed: free it before the next
            del df[c]
            pa.default_memory_pool().release_unused()
    del df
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
    for note in notes:
        warnings.warn(f"{where}: {note}", DataWarning, stacklevel=3)
    meta = {**meta, "data_notes": notes} if notes else meta
    return Record(
        time=times,
        u=V[:, :nu],
        y=V[:, nu : nu + ny],
        r=V[:, nu + ny :] if V.shape[1] > nu + ny else None,
        model=model,
        meta=meta,
        segments=tuple(starts),
    )
