"""A historian table's time axis: timestamps or numbers to the model's time unit, its
order, its sample interval and gaps, and how many of its rows make one model sample."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

from mpmkit.data._table import DataWarning, RowLabels
from mpmkit.errors import DataError, NoDataYet
from mpmkit.models import TIME_UNITS, ProcessModel

#: A jump in time larger than this many sample intervals is a gap.
_GAP_FACTOR = 1.5


def _unit_factor(unit: str, to: str, where: str) -> float:
    if unit not in TIME_UNITS or to not in TIME_UNITS:
        bad = unit if unit not in TIME_UNITS else to
        raise DataError(f"{where}: unknown time unit {bad!r} (use {', '.join(TIME_UNITS)})")
    return TIME_UNITS[unit] / TIME_UNITS[to]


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


def _check_order(t: np.ndarray, where: str, row: RowLabels, unit: str) -> None:
    dt_all = np.diff(t)
    same = np.flatnonzero(dt_all == 0)
    if same.size:
        raise DataError(f"{where}: duplicate timestamp at {row(same[0] + 1)}")
    back = np.flatnonzero(dt_all < 0)
    if back.size:
        k = int(back[0])
        # one row whose time leaps ahead of both neighbours is a malformed row, not a clock
        ahead = k >= 1 and t[k + 1] > t[k - 1] and dt_all[k - 1] > 10 * np.median(dt_all[:k])
        why = (
            f"{row(k)} leaps ahead of the rows on both sides of it: a malformed or "
            "mistyped time there?"
            if ahead
            else "local times across a clock change set back? export them with UTC offsets, "
            "or in UTC"
        )
        raise DataError(
            f"{where}: time decreases at {row(k + 1)} ({t[k + 1]:g} {unit}), by "
            f"{-dt_all[k]:g} {unit} from {row(k)} ({t[k]:g} {unit}) ({why})"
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
