"""Closed-loop records as a historian keeps them, and their CSV / Parquet files.

A record holds time, MVs, CVs and set-points in engineering units (operating point plus
deviation). Files carry the model and the run's settings as metadata, so a later
``mpmkit diagnose FILE`` needs no other flag: a CSV begins with ``# mpmkit-meta: {json}``;
a Parquet file stores the same JSON under the key-value metadata key ``mpmkit``.
"""

from __future__ import annotations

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

    def __post_init__(self) -> None:
        n = self.time.shape[0]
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


def read_record(path: str | Path, model: ProcessModel | None = None) -> Record:
    """Read a file written by `Record.write` (or any file with the same columns).

    Parameters
    ----------
    path : path
        CSV or Parquet file.
    model : ProcessModel, optional
        The model to judge the data against; default the model stored in the file.
    """
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise DataError(f"{path}: file is empty")
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            meta = _read_meta_csv(path)
            df = pd.read_csv(path, comment=None, skiprows=1 if meta else 0)
        elif suffix in (".parquet", ".pq"):
            table = pq.read_table(path)
            raw = (table.schema.metadata or {}).get(_META_KEY.encode())
            meta = json.loads(raw) if raw else {}
            df = table.to_pandas()
        else:
            raise DataError(f"{path}: unknown file type {suffix!r} (use .csv or .parquet)")
    except (pd.errors.ParserError, pa.ArrowInvalid, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: cannot be read: {exc}") from None
    except pd.errors.EmptyDataError:
        raise DataError(f"{path}: file has no data rows") from None
    if model is None:
        if "model" not in meta:
            raise DataError(f"{path}: file carries no model metadata; name the model with --model")
        try:
            model = model_from_dict(meta["model"])
        except ModelError as exc:
            raise DataError(f"{path}: stored model is unusable: {exc}") from None
    if len(df) == 0:
        raise DataError(f"{path}: file has no data rows")
    if "time" not in df.columns:
        raise DataError(f"{path}: missing column 'time'")
    needed = [*model.input_names, *model.output_names]
    missing = [c for c in needed if c not in df.columns]
    if missing:
        raise DataError(f"{path}: missing column(s) {', '.join(missing)} of model {model.name}")

    def numeric(cols: list[str]) -> np.ndarray:
        out = np.empty((len(df), len(cols)))
        for n, c in enumerate(cols):
            values = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float)
            bad = np.flatnonzero(np.isnan(values) & df[c].notna().to_numpy())
            if bad.size:
                raise DataError(
                    f"{path}: column {c!r} row {bad[0] + 1}: "
                    f"non-numeric value {df[c].iloc[bad[0]]!r}"
                )
            out[:, n] = values
        return out

    time = numeric(["time"])[:, 0]
    u = numeric(model.input_names)
    y = numeric(model.output_names)
    sp_cols = [c + SETPOINT_SUFFIX for c in model.output_names]
    r = numeric(sp_cols) if all(c in df.columns for c in sp_cols) else None
    meta = {k: v for k, v in meta.items() if k not in ("model", "time_unit")}
    meta["source"] = str(path)
    return Record(time=time, u=u, y=y, r=r, model=model, meta=meta)
