"""Reading recorded data files (CSV with a metadata line, or Parquet) into a `Record`."""

from __future__ import annotations

import csv
import dataclasses
import json
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mpmkit.data._historian import (
    DataWarning,
    HistorianSettings,
    RowLabels,
    TableSource,
    to_record,
    unused_columns,
)
from mpmkit.data._record import _CSV_PREFIX, _META_KEY, SETPOINT_SUFFIX, Record, split_tuning
from mpmkit.errors import DataError, ModelError, NoDataYet
from mpmkit.files import DATA_BYTES, check_input
from mpmkit.models import ProcessModel, model_differences, model_from_dict

__all__ = ["read_record"]


def _csv_head(path: Path) -> tuple[dict, list[str]]:
    """(metadata, header fields) of a CSV; a byte-order mark is allowed."""
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            first = fh.readline()
            meta = None
            if first.startswith(_CSV_PREFIX):
                try:
                    meta = json.loads(first[len(_CSV_PREFIX) :])
                except json.JSONDecodeError as exc:
                    raise DataError(
                        f"{path}:1: metadata line is not valid JSON ({exc.msg})"
                    ) from None
                if not isinstance(meta, dict):
                    raise DataError(f"{path}:1: metadata line is not a JSON object")
                first = fh.readline()
    except UnicodeDecodeError as exc:
        raise DataError(
            f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset "
            f"{exc.start}); export the file as UTF-8"
        ) from None
    try:
        header = next(csv.reader([first]), [])
    except csv.Error as exc:
        raise DataError(f"{path}: the header line cannot be read ({exc})") from None
    return meta, [h.strip() for h in header]


def _check_header(path: Path, header: list[str], line: int) -> None:
    seen: dict[str, int] = {}
    for n, name in enumerate(header, start=1):
        if name in seen:
            raise DataError(
                f"{path}:{line}: column {name!r} appears twice (fields {seen[name]} and {n}); "
                "which one holds the data is ambiguous"
            )
        seen[name] = n


def _parquet_meta(path: Path, schema: pa.Schema) -> dict:
    raw = (schema.metadata or {}).get(_META_KEY.encode())
    if not raw:
        return {}
    try:
        meta = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(
            f"{path}: the file's {_META_KEY!r} metadata is not valid JSON ({exc}); "
            "name the model with --model"
        ) from None
    if not isinstance(meta, dict):
        raise DataError(f"{path}: the file's {_META_KEY!r} metadata is not a JSON object")
    return meta


def _open(path: Path) -> tuple[dict, list[str], int | None]:
    """(metadata, column names, line of the first data row or None) of a data file."""
    check_input(path, "data", DataError, DATA_BYTES)
    if path.stat().st_size == 0:
        raise NoDataYet(f"{path}: file is empty")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        meta, header = _csv_head(path)
        line = 1 if meta is None else 2  # the header's line
        _check_header(path, header, line)
        return meta or {}, header, line + 1
    if suffix in (".parquet", ".pq"):
        try:
            schema = pq.read_schema(path)
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise DataError(f"{path}: cannot be read as Parquet: {exc}") from None
        names = list(schema.names)
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise DataError(f"{path}: column(s) {', '.join(dup)} appear twice")
        return _parquet_meta(path, schema), names, None
    raise DataError(f"{path}: unknown file type {suffix!r} (use .csv or .parquet)")


def _read_columns(
    path: Path, wanted: list[str] | None, skip: int, header: list[str]
) -> pd.DataFrame:
    """The table (only the ``wanted`` columns of ``header`` that exist, when given)."""
    try:
        if path.suffix.lower() == ".csv":
            df = pd.read_csv(
                path,
                skiprows=skip,
                encoding="utf-8-sig",
                usecols=(lambda c: c.strip() in wanted) if wanted else None,
                low_memory=False,
                index_col=False,  # a trailing comma on data rows does not shift columns
            )
            df.columns = [str(c).strip() for c in df.columns]
        else:
            cols = [c for c in wanted if c in set(header)] if wanted else list(header)
            # column by column, each decoded and converted before the next is read: peak
            # memory stays near the table's own size (a whole-table read decodes every
            # column at once, twice the table's size on a year of 3-s data)
            pf = pq.ParquetFile(path)
            df = pd.DataFrame({c: _parquet_column(pf, c) for c in cols}, copy=False)
    except (ValueError, pa.ArrowException, UnicodeDecodeError, OSError, csv.Error) as exc:
        if isinstance(exc, pd.errors.EmptyDataError):
            raise NoDataYet(f"{path}: file has no data rows") from None
        raise DataError(f"{path}: cannot be read: {exc}") from None
    if len(df) == 0:
        raise NoDataYet(f"{path}: file has no data rows")
    if path.suffix.lower() == ".csv" and _unterminated(path):
        # a file cut while written ends inside a value (4. for 4.487): never data
        warnings.warn(
            f"{path}: the last line has no line end (a file cut while being written?): "
            f"its row is left out; end the file with a newline to keep it",
            DataWarning,
            stacklevel=4,
        )
        df = df.iloc[:-1]
        if len(df) == 0:
            raise DataError(f"{path}: file has no complete data rows")
    return df


def _unterminated(path: Path) -> bool:
    """True when the file's last line has no line end (spaces or tabs after the last line
    end are no line)."""
    with open(path, "rb") as fh:
        fh.seek(max(0, path.stat().st_size - 256))
        tail = fh.read().rstrip(b" \t")
    return bool(tail) and not tail.endswith((b"\n", b"\r"))


def _parquet_column(pf: pq.ParquetFile, name: str) -> pd.Series:
    """One column of a Parquet file as a pandas Series, Arrow's buffers handed back."""
    series = pf.read(columns=[name]).column(0).to_pandas()
    pa.default_memory_pool().release_unused()
    return series


def _model_of(path: Path, meta: dict, model: ProcessModel | None) -> ProcessModel:
    """The model to judge the data against: ``model``, else the one the file stores;
    a stored model that differs from ``model``, or borrows a built-in's name, is warned."""
    stored = None
    if "model" in meta:
        try:
            stored = model_from_dict(meta["model"])
        except (ModelError, KeyError, TypeError, ValueError) as exc:
            if model is None:
                raise DataError(
                    f"{path}: stored model is unusable ({exc}); name the model",
                    parameter="model",
                ) from None
            warnings.warn(
                f"{path}: the file's stored model is unusable ({exc}); it is diagnosed "
                f"against model {model.name} as asked",
                DataWarning,
                stacklevel=3,
            )
    if model is None:
        if stored is None:
            raise DataError(
                f"{path}: file carries no model metadata; name the model", parameter="model"
            )
        _check_builtin_name(path, stored)
        return stored
    for diff in model_differences(stored, model) if stored is not None else []:
        warnings.warn(
            f"{path}: the file was recorded with another model ({diff}); it is "
            f"diagnosed against model {model.name} as asked",
            DataWarning,
            stacklevel=3,
        )
    return model


def _check_builtin_name(path: Path, model: ProcessModel) -> None:
    """Warn when the stored model borrows a built-in's name but is not that model."""
    from mpmkit.models import BUILTIN_MODELS

    if model.name in BUILTIN_MODELS:
        diffs = model_differences(model, BUILTIN_MODELS[model.name]())
        if diffs:
            warnings.warn(
                f"{path}: the stored model is named {model.name!r} but is not the built-in "
                f"{model.name} ({diffs[0]}); the stored model is used",
                DataWarning,
                stacklevel=4,
            )


def _wanted(path: Path, header: list[str], model, columns: dict, time_column: str) -> list:
    """The columns to read: time, the model's variables and the mapped tags; a header
    that has none of them, or lacks the time column, is an error naming what it has."""
    names = {*model.input_names, *model.output_names}
    names |= {c + SETPOINT_SUFFIX for c in model.output_names}
    wanted = [time_column, *names, *(t for t, n in columns.items() if n in names)]
    if not set(wanted) & set(header):
        raise DataError(
            f"{path}: none of the model's columns ({', '.join(sorted(names))}) or "
            f"{time_column!r} is in the header ({', '.join(header[:8]) or 'empty'}); "
            "is the file comma-separated?"
        )
    if time_column not in header:
        raise DataError(
            f"{path}: no time column {time_column!r}; the file's columns are "
            f"{', '.join(header[:12]) or 'none'} (name the time column with --time-column)"
        )
    unused_columns(header, columns, time_column, model, str(path))
    return wanted


def _merged_columns(header: list[str], given: dict, default: dict) -> dict[str, str]:
    """The tag map: the default's tags the file has, unless the given map names the same
    variable (the given map wins a name), and the given map."""
    kept = {t: n for t, n in default.items() if t in header and n not in given.values()}
    return {**kept, **given}


def read_record(
    path: str | Path,
    model: ProcessModel | None = None,
    columns: dict[str, str] | None = None,
    time_column: str = "time",
    time_unit: str | None = None,
    tolerance: float = 0.01,
    default_columns: dict[str, str] | None = None,
    missing: Sequence[str] = (),
) -> Record:
    """Read recorded data: a file written by `Record.write`, or a historian export.

    Parameters
    ----------
    path : path
        CSV or Parquet file.
    model : ProcessModel, optional
        The model to judge the data against; default the model stored in the file.
    columns : dict, optional
        Map from the file's tag names to the model's variable names (``<CV>_SP`` for
        set-points).
    time_column : str
        Column holding time: timestamps, or numbers in ``time_unit``.
    time_unit : str, optional
        Unit of a numeric time column (``s``, ``min``, ``h``, ``d``); default the model's.
    tolerance : float
        Relative tolerance on the sample interval.
    default_columns : dict, optional
        A map kept with the model (a model file's ``[columns]``): used for the tags the
        file has, ignored for those it has not (a file that names the model's variables
        itself); ``columns`` wins where both name a tag.
    missing : sequence of str, optional
        Texts a historian writes into a cell it has no value for (``Bad``, ``I/O Timeout``,
        ``Shutdown``): read as missing values (gaps), with a warning counting them; any
        other text in a signal column is an error naming the cell.

    Returns
    -------
    Record
        The data in the model's units, split into gap-free segments.

    Notes
    -----
    Rows with a missing or non-finite value, and jumps in time of more than 1.5 sample
    intervals, are gaps: the record is split into segments there (never interpolated
    across), with a warning. Data sampled faster than the model are averaged into blocks of
    the model's sample time; data sampled slower are an error.

    Examples
    --------
    >>> import mpmkit, tempfile
    >>> rec = mpmkit.simulate(mpmkit.models.wood_berry(), "none", "step", hours=2)
    >>> read_record(rec.write(tempfile.mkdtemp() + "/wb.csv")).tuning == rec.tuning
    True
    """
    path = Path(path)
    meta, header, first_line = _open(path)
    asked = _Asked(columns, time_column, time_unit, tolerance, default_columns, missing)
    return _to_record(path, model, meta, header, first_line, asked)


@dataclass(frozen=True)
class _Asked:
    """What `read_record` was asked for beside the file and the model."""

    columns: dict[str, str] | None
    time_column: str
    time_unit: str | None
    tolerance: float
    default_columns: dict[str, str] | None
    missing: Sequence[str]


def _to_record(path: Path, given: ProcessModel | None, meta: dict, header: list[str],
               first_line: int | None, asked: _Asked) -> Record:  # fmt: skip
    """`read_record` once the file is open: the model, the columns to read, the record of
    them (`to_record`), the file's metadata kept (its tuning typed, `split_tuning`) but for
    the model and time unit."""
    model = _model_of(path, meta, given)
    time_unit = asked.time_unit
    if given is None and time_unit is None:
        time_unit = meta.get("time_unit", model.time_unit)
    default_columns = asked.default_columns or {}
    columns = _merged_columns(header, asked.columns or {}, default_columns)
    wanted = _wanted(path, header, model, columns, asked.time_column)
    df = _read_columns(path, wanted, 1 if first_line == 3 else 0, header)
    meta = {k: v for k, v in meta.items() if k not in ("model", "time_unit")}
    meta, tuning = split_tuning(meta, where=f"{path}: the record's tuning")
    meta["source"] = str(path)
    settings = HistorianSettings(
        columns, asked.time_column, time_unit, asked.tolerance, tuple(asked.missing)
    )
    source = TableSource(
        str(path),
        RowLabels(first_line, path if first_line else None),
        header=header,
        unmapped={n: t for t, n in default_columns.items() if t not in header},
    )
    record = to_record(df, model, meta, settings, source, consume=True)
    # the table's columns live in Arrow's memory pool (a zero-copy conversion), which keeps
    # freed memory for reuse: hand it back once the record holds its own copy (a year of
    # 10-s data: 280 MB)
    del df
    pa.default_memory_pool().release_unused()
    return dataclasses.replace(record, **tuning) if tuning["tuning"] is not None else record
