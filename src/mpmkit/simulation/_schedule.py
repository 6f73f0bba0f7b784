"""A set-point offset schedule: realised offsets per sample, as a DCS would play them,
read from and written to CSV."""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mpmkit.errors import ScenarioError
from mpmkit.files import DATA_BYTES, read_text_input, write_atomic
from mpmkit.models import TIME_UNITS, ProcessModel

__all__ = ["ExcitationSchedule"]


@dataclass(frozen=True)
class ExcitationSchedule:
    """Realised set-point offsets, one row per sample from t = 0 (a DCS offset schedule).

    ``offsets``: (n, len(cvs)) in CV engineering units; ``cvs``: the CV names of the
    columns; ``sample_time`` and ``time_unit`` must be the model's.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> sched = ExcitationSchedule(np.array([[0.1], [-0.1], [0.1]]), ("XD",), 1.0, "min")
    >>> len(sched)
    3
    >>> sched.setpoints(model, 3, np.random.default_rng(0))
    array([[96.1,  0.5],
           [95.9,  0.5],
           [96.1,  0.5]])
    """

    offsets: np.ndarray
    cvs: tuple[str, ...]
    sample_time: float
    time_unit: str
    name: str = "schedule"

    kind = "schedule"

    def __len__(self) -> int:
        return int(self.offsets.shape[0])

    def check(self, model: ProcessModel) -> None:
        where = f"excitation schedule {self.name!r}"
        if self.time_unit != model.time_unit or not math.isclose(
            self.sample_time, model.sample_time, rel_tol=1e-9
        ):
            raise ScenarioError(
                f"{where}: sample time {self.sample_time:g} {self.time_unit}, the model's is "
                f"{model.sample_time:g} {model.time_unit}"
            )
        for cv in self.cvs:
            if cv not in model.output_names:
                raise ScenarioError(
                    f"{where}: column {cv!r} is not a CV of model {model.name} "
                    f"({', '.join(model.output_names)})"
                )

    def setpoints(self, model: ProcessModel, n: int, rng: np.random.Generator) -> np.ndarray:
        self.check(model)
        if n > len(self):
            raise ScenarioError(
                f"excitation schedule {self.name!r} has {len(self)} samples; the run needs {n}"
            )
        r = np.tile(model.y_op, (n, 1))
        for c, cv in enumerate(self.cvs):
            r[:, model.output_index(cv)] += self.offsets[:n, c]
        return r

    def to_dict(self, model: ProcessModel | None = None) -> dict:
        return {"kind": "schedule", "name": self.name, "cvs": list(self.cvs), "samples": len(self)}

    def write_csv(self, path: str | Path, force: bool = True) -> Path:
        """``time`` (the time unit in the header) and one offset column per CV, written
        whole or not at all (`mpmkit.files.write_atomic`)."""

        def write(tmp: Path) -> None:
            with tmp.open("w", newline="", encoding="utf-8") as f:
                f.write(
                    f"# mpmkit set-point offsets; sample time {self.sample_time:g} "
                    f"{self.time_unit}\n"
                )
                w = csv.writer(f)
                w.writerow([f"time [{self.time_unit}]", *self.cvs])
                t = np.arange(len(self)) * self.sample_time
                for k in range(len(self)):
                    w.writerow([f"{t[k]:.10g}", *(f"{x:.10g}" for x in self.offsets[k])])

        return write_atomic(path, write, force)


def _read_schedule(path: Path) -> ExcitationSchedule:
    text = read_text_input(path, "excitation schedule", ScenarioError, DATA_BYTES)
    rows = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    if len(rows) < 3:
        raise ScenarioError(f"{path}: an offset schedule needs a header and at least 2 rows")
    head = next(csv.reader([rows[0]]))
    m = re.match(r"^time \[([a-z]+)\]$", head[0].strip())
    if m is None or m.group(1) not in TIME_UNITS:
        raise ScenarioError(
            f"{path}:1: the first column must be 'time [UNIT]' with UNIT one of "
            f"{', '.join(TIME_UNITS)}; found {head[0]!r}"
        )
    cvs = tuple(h.strip() for h in head[1:])
    if not cvs or len(set(cvs)) != len(cvs):
        raise ScenarioError(f"{path}:1: CV columns must be named once each: {head[1:]}")
    data = np.empty((len(rows) - 1, len(head)))
    for k, row in enumerate(csv.reader(rows[1:])):
        try:
            vals = [float(x) for x in row]
            if len(vals) != len(head) or not all(map(math.isfinite, vals)):
                raise ValueError
        except ValueError:
            raise ScenarioError(
                f"{path}: data row {k + 1}: expected {len(head)} finite numbers, got {row!r}"
            ) from None
        data[k] = vals
    dt = np.diff(data[:, 0])
    ts = float(dt[0])
    if not (ts > 0 and np.allclose(dt, ts, rtol=1e-6, atol=1e-9 * ts)):
        raise ScenarioError(f"{path}: time must step by one constant sample time")
    if abs(data[0, 0]) > 1e-9 * ts:
        raise ScenarioError(f"{path}: time must start at 0, found {data[0, 0]:g}")
    return ExcitationSchedule(data[:, 1:], cvs, ts, m.group(1), name=path.name)
