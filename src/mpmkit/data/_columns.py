"""A historian table's columns: tags mapped to the model's names, every variable present,
units rows under the header skipped, unused columns said."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

from mpmkit.data._record import SETPOINT_SUFFIX
from mpmkit.data._table import (
    DataWarning,
    HistorianSettings,
    TableSource,
    _listed,
    _variable,
)
from mpmkit.errors import DataError
from mpmkit.models import ProcessModel


def _named_columns(
    df: pd.DataFrame,
    model: ProcessModel,
    settings: HistorianSettings,
    source: TableSource,
    inplace: bool = False,
) -> pd.DataFrame:
    """``df`` with tags renamed to model names; every model variable and time present
    (``inplace``: renamed in place, so that dropping a column of the result frees it;
    ``source.header``: the file's columns, named when some are missing;
    ``source.unmapped``: model name → a default map's tag the file lacks, said with its
    name)."""
    where, columns = source.where, settings.columns
    _check_map(model, where, columns, settings.time_column)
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
    _check_present(df, model, settings, source)
    return df


def _check_map(model: ProcessModel, where: str, columns: dict[str, str], time_column: str):
    """`DataError` when the time column is a variable's name or the map names no variable."""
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


def _check_present(
    df: pd.DataFrame, model: ProcessModel, settings: HistorianSettings, source: TableSource
) -> None:
    """`DataError` on a column named twice, or the time or a model variable's missing."""
    where, columns, time_column = source.where, settings.columns, settings.time_column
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
        mapped = {**(source.unmapped or {}), **{name: tag for tag, name in columns.items()}}
        missing = [
            f"{c} (mapped from {mapped[c]!r}, which the file does not have)" if c in mapped else c
            for c in missing
        ]
        hint = "; map tags with [columns] in the model file or the columns map (--column TAG=NAME)"
        header = source.header
        raise DataError(  # no parameter: no flag was wrong, the file lacks a column
            f"{where}: missing column(s) {', '.join(missing)} of model {model.name}{hint} "
            f"(the file's columns: {_listed(header if header is not None else df.columns)})"
        )


def unused_columns(
    header: list[str], columns: dict[str, str], time_column: str, model: ProcessModel, where: str
) -> None:
    """Warn when the record will have no set-points for every CV while the file has
    columns nothing reads (an unmapped ``TI-101.SP``): the spectral estimate and the
    gates need them, and a silent drop changes verdicts. ``columns``: tag → model name.

    Returns
    -------
    None
        A `DataWarning` naming the unused columns, when there are some.

    Examples
    --------
    >>> import warnings
    >>> from mpmkit.models import mill
    >>> header = ["time", "CFF", "MFO", "SFW", "PSE", "JT", "SLEV", "TI-101.SP"]
    >>> with warnings.catch_warnings(record=True) as said:
    ...     warnings.simplefilter("always")
    ...     unused_columns(header, {}, "time", mill(), "plant.csv")
    >>> "TI-101.SP" in str(said[0].message)
    True
    """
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
