"""Closed-loop records as a historian keeps them, and their CSV / Parquet files.

A record holds time, MVs, CVs and set-points in engineering units (operating point plus
deviation). Files carry the model and the run's settings as metadata, so a later
``mpmkit diagnose FILE`` needs no other flag: a CSV begins with ``# mpmkit-meta: {json}``;
a Parquet file stores the same JSON under the key-value metadata key ``mpmkit``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from mpmkit._json import dumps
from mpmkit._summary import Summary
from mpmkit.errors import DataError
from mpmkit.files import write_atomic
from mpmkit.models import ProcessModel, model_to_dict

if TYPE_CHECKING:
    from mpmkit.control import MPCTuning

__all__ = ["SETPOINT_SUFFIX", "Record", "TuningSource"]

TuningSource = Literal["record", "model file", "defaults"]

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
    segments : tuple of int
        First sample of each gap-free segment.
    tuning : MPCTuning or None
        The MPC tuning the loop ran with, when known.
    tuning_source : {"record", "model file", "defaults"} or None
        Where ``tuning`` comes from: the record itself (the simulator's), a model file's
        ``[mpc]`` table, or the controller's defaults (a guess).

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import mill
    >>> m = mill()
    >>> n = 4
    >>> rec = Record(np.arange(n) * m.sample_time, np.tile(m.u_op, (n, 1)),
    ...              np.tile(m.y_op, (n, 1)), None, m)
    >>> rec.n_samples, rec.tuning is None, rec.noise_free
    (4, True, False)
    """

    time: np.ndarray
    u: np.ndarray
    y: np.ndarray
    r: np.ndarray | None
    model: ProcessModel
    meta: dict = field(default_factory=dict)
    segments: tuple[int, ...] = (0,)
    tuning: MPCTuning | None = None
    tuning_source: TuningSource | None = None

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

    @property
    def starts_at_rest(self) -> bool:
        """Whether the record starts at rest: the simulator's records do (and say so in
        their metadata); a historian export does not, so a warm-up is dropped."""
        meta = self.meta
        return meta.get("initial_state") == "rest" or str(meta.get("generator", "")).startswith(
            "mpmkit"
        )

    @property
    def noise_free(self) -> bool:
        """Whether the record says it was simulated without measurement noise (by mpmkit,
        with no ``noise`` in its metadata): nothing was fed back through the controller."""
        meta = self.meta
        return str(meta.get("generator", "")).startswith("mpmkit") and not meta.get("noise")

    def summary(self) -> Summary:
        """Per variable: unit, min, mean, max and limits.

        Returns
        -------
        Summary
            One row per MV, then per CV; ``str()`` or ``as_text()`` for a terminal.

        Examples
        --------
        >>> import numpy as np
        >>> from mpmkit.models import wood_berry
        >>> m = wood_berry()
        >>> rec = Record(np.arange(3.0), np.tile(m.u_op, (3, 1)), np.tile(m.y_op, (3, 1)),
        ...              None, m)
        >>> rec.summary().rows[2][:3]
        ('XD', 'mol %', '96')
        """
        m = self.model
        rows = []
        for arr, vars_ in ((self.u, m.inputs), (self.y, m.outputs)):
            for j, v in enumerate(vars_):
                col = arr[:, j]
                rows.append(
                    (v.name, v.unit, f"{col.min():.5g}", f"{col.mean():.5g}",
                     f"{col.max():.5g}", f"[{v.low:g}, {v.high:g}]")
                )  # fmt: skip
        title = (
            f"Record of model {m.name}: {self.n_samples} samples of {m.sample_time:g} "
            f"{m.time_unit}, {len(self.segments)} segment(s)"
        )
        return Summary(title, ("variable", "unit", "min", "mean", "max", "limits"), tuple(rows))

    def _repr_html_(self) -> str:
        return self.summary().as_html()

    def metadata(self) -> dict:
        """What a file stores beside the data: `meta`, the tuning, the model and time unit."""
        tuning = {} if self.tuning is None else {"tuning": self.tuning.to_dict()}
        if self.tuning_source is not None:
            tuning["tuning_source"] = self.tuning_source
        return {
            **self.meta,
            **tuning,
            "model": model_to_dict(self.model),
            "time_unit": self.model.time_unit,
        }

    def write(self, path: str | Path, force: bool = True) -> Path:
        """Write CSV (``.csv``) or Parquet (``.parquet``/``.pq``) with the metadata.

        The file is written under a unique temporary name beside ``path`` and renamed onto
        it, so it is whole or absent; with ``force=False`` an existing file is refused."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".csv", ".parquet", ".pq"):
            raise DataError(f"{path}: output must end in .csv or .parquet")
        if path.is_dir():
            raise DataError(f"{path} is a folder; name a file in it")
        df = self.to_pandas()
        meta = dumps(self.metadata(), separators=(",", ":"))

        def write(tmp: Path) -> None:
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

        return write_atomic(path, write, force)


def split_tuning(meta: dict, where: str = "the record's tuning") -> tuple[dict, dict]:
    """``meta`` without its ``tuning`` and ``tuning_source`` keys, and those two as the
    `Record` fields (``{"tuning": MPCTuning | None, "tuning_source": …}``): a file's stored
    tuning (source ``"record"`` unless the file says otherwise).

    Returns
    -------
    tuple of dict
        ``(meta, fields)``: the remaining metadata, and keyword arguments for `Record`.

    Examples
    --------
    >>> rest, fields = split_tuning({"seed": 1, "tuning": {"horizon": 40}})
    >>> rest, fields["tuning"].horizon, fields["tuning_source"]
    ({'seed': 1}, 40, 'record')
    """
    rest = {k: v for k, v in meta.items() if k not in ("tuning", "tuning_source")}
    stored = meta.get("tuning")
    if not stored:
        return rest, {"tuning": None, "tuning_source": None}
    from mpmkit.control import MPCTuning

    if not isinstance(stored, dict):
        raise DataError(f"{where} is not a table of settings: {stored!r}")
    source = meta.get("tuning_source") or "record"
    if source not in ("record", "model file", "defaults"):
        raise DataError(f"{where}: tuning_source={source!r} is not known")
    return rest, {"tuning": MPCTuning.from_dict(stored, where=where), "tuning_source": source}
