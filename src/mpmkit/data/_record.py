"""Closed-loop records as a historian keeps them, and their CSV / Parquet files.

A record holds time, MVs, CVs and set-points in engineering units (operating point plus
deviation). Files carry the model and the run's settings as metadata, so a later
``mpmkit diagnose FILE`` needs no other flag: a CSV begins with ``# mpmkit-meta: {json}``;
a Parquet file stores the same JSON under the key-value metadata key ``mpmkit``.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mpmkit.errors import DataError, ModelError
from mpmkit.models import ProcessModel, model_from_dict, model_to_dict

__all__ = ["Record", "read_record"]

_META_KEY = "mpmkit"
_CSV_PREFIX = "# mpmkit-meta: "
SETPOINT_SUFFIX = "_SP"


@dataclass(frozen=True)
class Record:
    """Recorded closed-loop data in engineering units.

    Parameters
    ----------
    time : (n,) array
        Sample times in the model's time unit.
    u : (n, n_in) array
        Applied MVs, in the model's input order.
    y : (n, n_out) array
        Measured CVs, in the model's output order.
    r : (n, n_out) array or None
        CV set-points, when recorded.
    model : ProcessModel
        The controller's model the data are to be judged against.
    meta : dict
        How the data came about (scenario, seed, excitation, …), JSON-ready.
    """

    time: np.ndarray
    u: np.ndarray
    y: np.ndarray
    r: np.ndarray | None
    model: ProcessModel
    meta: dict = field(default_factory=dict)
    segments: tuple[int, ...] = (0,)

    def __post_init__(self) -> None:
        n = self.time.shape[0]
        if (
            not self.segments
            or self.segments[0] != 0
            or any(b <= a for a, b in zip(self.segments, self.segments[1:], strict=False))
            or self.segments[-1] >= max(n, 1)
        ):
            raise DataError(f"segment starts {self.segments} do not fit {n} samples")
        nu, ny = len(self.model.inputs), len(self.model.outputs)
        if self.u.shape != (n, nu) or self.y.shape != (n, ny):
            raise DataError(
                f"record shapes disagree: time {self.time.shape}, "
                f"u {self.u.shape}, y {self.y.shape}"
            )
        if self.r is not None and self.r.shape != (n, ny):
            raise DataError(f"set-points have shape {self.r.shape}, expected {(n, ny)}")

    @property
    def n_samples(self) -> int:
        return self.time.shape[0]

    def segment_slices(self) -> list[slice]:
        """One slice per gap-free segment of the record."""
        bounds = [*self.segments, self.n_samples]
        return [slice(a, b) for a, b in itertools.pairwise(bounds)]

    @property
    def du(self) -> np.ndarray:
        """MVs in deviation from the model's operating point."""
        return self.u - self.model.u_op

    @property
    def dy(self) -> np.ndarray:
        """CVs in deviation from the model's operating point."""
        return self.y - self.model.y_op

    @property
    def dr(self) -> np.ndarray | None:
        return None if self.r is None else self.r - self.model.y_op

    def to_pandas(self) -> pd.DataFrame:
        """Columns ``time``, the MVs, the CVs and ``<CV>_SP``, named as the model names them."""
        cols = {"time": self.time}
        for j, v in enumerate(self.model.inputs):
            cols[v.name] = self.u[:, j]
        for i, v in enumerate(self.model.outputs):
            cols[v.name] = self.y[:, i]
        if self.r is not None:
            for i, v in enumerate(self.model.outputs):
                cols[v.name + SETPOINT_SUFFIX] = self.r[:, i]
        return pd.DataFrame(cols)

    def metadata(self) -> dict:
        return {**self.meta, "model": model_to_dict(self.model), "time_unit": self.model.time_unit}

    def write(self, path: str | Path) -> Path:
        """Write CSV (``.csv``) or Parquet (``.parquet``/``.pq``) with the metadata."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".csv", ".parquet", ".pq"):
            raise DataError(f"{path}: output must end in .csv or .parquet")
        if path.parent and not path.parent.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
        df = self.to_pandas()
        meta = json.dumps(self.metadata(), separators=(",", ":"))
        tmp = path.with_name(path.name + ".part")
        if suffix == ".csv":
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                fh.write(_CSV_PREFIX + meta + "\n")
                df.to_csv(fh, index=False, float_format="%.10g")
        else:
            table = pa.Table.from_pandas(df, preserve_index=False)
            table = table.replace_schema_metadata(
                {**(table.schema.metadata or {}), _META_KEY: meta}
            )
            pq.write_table(table, tmp)
        tmp.replace(path)  # nothing half-written under the real name
        return path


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
    from mpmkit.data._historian import to_record

    path = Path(path)
    df, meta = _read_table(path)
    if model is None:
        if "model" not in meta:
            raise DataError(f"{path}: file carries no model metadata; name the model with --model")
        try:
            model = model_from_dict(meta["model"])
        except ModelError as exc:
            raise DataError(f"{path}: stored model is unusable: {exc}") from None
        if time_unit is None:
            time_unit = meta.get("time_unit", model.time_unit)
    meta = {k: v for k, v in meta.items() if k not in ("model", "time_unit")}
    meta["source"] = str(path)
    return to_record(df, model, meta, str(path), columns or {}, time_column, time_unit, tolerance)
