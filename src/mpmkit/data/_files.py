"""Reading recorded data files (CSV with a metadata line, or Parquet) into a `Record`."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mpmkit.data._historian import to_record
from mpmkit.data._record import _CSV_PREFIX, _META_KEY, Record
from mpmkit.errors import DataError, ModelError
from mpmkit.models import ProcessModel, model_from_dict

__all__ = ["read_record"]


def _read_meta_csv(path: Path) -> dict:
    with open(path, encoding="utf-8") as fh:
        first = fh.readline()
    if first.startswith(_CSV_PREFIX):
        try:
            return json.loads(first[len(_CSV_PREFIX) :])
        except json.JSONDecodeError as exc:
            raise DataError(f"{path}:1: metadata line is not valid JSON ({exc.msg})") from None
    return {}


def _read_table(path: Path) -> tuple[pd.DataFrame, dict]:
    if not path.exists():
        raise DataError(f"{path}: no such file")
    if path.is_dir():
        raise DataError(f"{path}: is a folder, not a data file")
    if path.stat().st_size == 0:
        raise DataError(f"{path}: file is empty")
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            meta = _read_meta_csv(path)
            df = pd.read_csv(path, skiprows=1 if meta else 0)
        elif suffix in (".parquet", ".pq"):
            table = pq.read_table(path)
            raw = (table.schema.metadata or {}).get(_META_KEY.encode())
            meta = json.loads(raw) if raw else {}
            df = table.to_pandas()
        else:
            raise DataError(f"{path}: unknown file type {suffix!r} (use .csv or .parquet)")
    except (pd.errors.ParserError, pa.ArrowInvalid, UnicodeDecodeError, OSError) as exc:
        raise DataError(f"{path}: cannot be read: {exc}") from None
    except pd.errors.EmptyDataError:
        raise DataError(f"{path}: file has no data rows") from None
    if len(df) == 0:
        raise DataError(f"{path}: file has no data rows")
    return df, meta


def read_record(
    path: str | Path,
    model: ProcessModel | None = None,
    columns: dict[str, str] | None = None,
    time_column: str = "time",
    time_unit: str | None = None,
    tolerance: float = 0.01,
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

    Notes
    -----
    Rows with a missing or non-finite value, and jumps in time of more than 1.5 sample
    intervals, are gaps: the record is split into segments there (never interpolated
    across), with a warning. Data sampled faster than the model are averaged into blocks of
    the model's sample time; data sampled slower are an error.
    """
    path = Path(path)
    df, meta = _read_table(path)
    if model is None:
        if "model" not in meta:
            raise DataError(
                f"{path}: file carries no model metadata; name the model", parameter="model"
            )
        try:
            model = model_from_dict(meta["model"])
        except ModelError as exc:
            raise DataError(f"{path}: stored model is unusable: {exc}") from None
        if time_unit is None:
            time_unit = meta.get("time_unit", model.time_unit)
    meta = {k: v for k, v in meta.items() if k not in ("model", "time_unit")}
    meta["source"] = str(path)
    return to_record(df, model, meta, str(path), columns or {}, time_column, time_unit, tolerance)
