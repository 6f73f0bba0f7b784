"""A process model: the transfer matrix plus what an engineer knows of each variable."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mpmkit.errors import ModelError
from mpmkit.limits import MAGNITUDE, MAX_DELAY_SAMPLES, MAX_NAME, count_text, moves
from mpmkit.models._matrix import TransferMatrix

__all__ = [
    "ExperimentDefaults",
    "ProcessModel",
    "Variable",
    "model_from_dict",
    "model_to_dict",
]


@dataclass(frozen=True)
class Variable:
    """A manipulated or controlled variable in engineering units.

    Parameters
    ----------
    name : str
        Tag used everywhere (data columns, scenario files, reports).
    unit : str
        Engineering unit of the model's values (e.g. ``"m³/h"``, ``"fraction"``).
    op : float
        Operating point: the model works in deviations from it.
    low, high : float
        Operating limits (input bounds for an MV, soft output limits for a CV).
    description : str
        One line for people.

    Examples
    --------
    >>> v = Variable("TOUT", "degC", op=80.0, low=60.0, high=95.0, description="outlet")
    >>> v.high - v.low
    35.0
    """

    name: str
    unit: str
    op: float
    low: float
    high: float
    description: str = ""

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("_", "").isalnum():
            raise ModelError(f"variable name {self.name!r} must be a non-empty alphanumeric tag")
        if self.name == "time":
            raise ModelError(
                "variable name 'time' is the data files' time column; name the variable "
                "otherwise (a tag map in [columns] can still read a file's 'time' tag into it)"
            )
        for key in ("op", "low", "high"):
            v = getattr(self, key)
            if not math.isfinite(float(v)) or abs(float(v)) > MAGNITUDE:
                raise ModelError(
                    f"variable {self.name}: {key}={v!r} must be finite, within ±{MAGNITUDE:g}"
                )
        if not self.low < self.high:
            raise ModelError(
                f"variable {self.name}: low={self.low} must be below high={self.high}"
            )
        if not self.low <= self.op <= self.high:
            raise ModelError(
                f"variable {self.name}: op={self.op} lies outside [{self.low}, {self.high}]"
            )

    @property
    def range(self) -> float:
        return self.high - self.low

    @property
    def label(self) -> str:
        return f"{self.name} [{self.unit}]"

    def moves(self, x: np.ndarray) -> bool:
        """Whether ``x``, a signal of this variable, moves: its standard deviation is above
        1e-9 of the variable's range (below that it is held, e.g. in manual or at a limit).

        Returns
        -------
        bool
            False for a constant signal (and for one with NaN in it).

        Examples
        --------
        >>> v = Variable("T", "K", 300.0, 250.0, 350.0)
        >>> v.moves(np.full(5, 300.0)), v.moves(np.array([300.0, 301.0]))
        (False, True)
        """
        return bool(moves(x, self.range))


@dataclass(frozen=True)
class ExperimentDefaults:
    """Set-point experiments a model's case study prescribes (used when a run names none).

    Parameters
    ----------
    dither : dict
        Dither / PRBS amplitude σ per CV, model units; CVs not named get the generic default.
    step_cv, step_to : str and float, optional
        The CV a set-point step moves by default and its new set-point, engineering units.
    scenario : str, optional
        The built-in mismatch scenario a run of this model uses when it names none
        (the mill's ``paper``); None: ``paper``, as for any model.
    mpc : dict
        The case study's MPC tuning as `mpmkit.control.MPCTuning` keywords (`simulate`
        uses it when given no tuning; a built-in model's ``[mpc]``); empty: the defaults.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> wood_berry().experiment.step_cv, ExperimentDefaults().dither
    ('XD', {})
    """

    dither: dict[str, float] = field(default_factory=dict)
    step_cv: str | None = None
    step_to: float | None = None
    mpc: dict = field(default_factory=dict)
    scenario: str | None = None

    def check(self, model: ProcessModel) -> None:
        for cv in (*self.dither, *([self.step_cv] if self.step_cv else [])):
            model.output_index(cv)


@dataclass(frozen=True)
class ProcessModel:
    """The controller's model of the plant, in deviation variables around ``op``.

    Parameters
    ----------
    name : str
        Short name (``"mill"`` for the built-in case).
    inputs, outputs : tuple of Variable
        MVs (columns of ``G``) and CVs (rows of ``G``).
    G : TransferMatrix
        Transfer matrix, time in ``time_unit``.
    time_unit : str
        Unit of time of every delay, pole and gain (``"h"`` for the mill).
    sample_time : float
        Controller and data sample time, in ``time_unit``.
    experiment : ExperimentDefaults, optional
        The case study's default dither and set-point step (the mill's: `MILL_EXPERIMENT`).

    Examples
    --------
    >>> from mpmkit.models import Element, TransferMatrix
    >>> model = ProcessModel(
    ...     "tank", (Variable("F", "m3/h", 10.0, 0.0, 20.0),),
    ...     (Variable("L", "%", 50.0, 0.0, 100.0),),
    ...     TransferMatrix([[Element(k=0.5, alpha=0.0, theta=0.1)]]), "h", 0.01,
    ... )
    >>> model.input_names, model.output_names, model.G.shape
    (['F'], ['L'], (1, 1))
    """

    name: str
    inputs: tuple[Variable, ...]
    outputs: tuple[Variable, ...]
    G: TransferMatrix
    time_unit: str
    sample_time: float
    description: str = ""
    meta: dict = field(default_factory=dict, compare=False)
    experiment: ExperimentDefaults | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        n_out, n_in = self.G.shape
        if len(str(self.name)) > MAX_NAME:
            raise ModelError(
                f"model name of {len(str(self.name)):,} characters ({str(self.name)[:40]!r}…): "
                f"a name has at most {MAX_NAME} (a long text belongs in description)"
            )
        if len(self.inputs) != n_in or len(self.outputs) != n_out:
            raise ModelError(
                f"model {self.name}: {len(self.outputs)} outputs × {len(self.inputs)} inputs "
                f"named, but G is {n_out} × {n_in}"
            )
        names = [v.name for v in (*self.inputs, *self.outputs)]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ModelError(f"model {self.name}: variable names repeat: {', '.join(dup)}")
        if not (math.isfinite(self.sample_time) and self.sample_time > 0):
            raise ModelError(f"model {self.name}: sample_time={self.sample_time!r} must be > 0")
        for i, j, e in self.G:
            if e is not None and e.theta / self.sample_time > MAX_DELAY_SAMPLES:
                raise ModelError(
                    f"model {self.name}: element {self.outputs[i].name}/{self.inputs[j].name}: "
                    f"delay {e.theta:g} {self.time_unit} is "
                    f"{count_text(e.theta / self.sample_time)} samples; at most "
                    f"{MAX_DELAY_SAMPLES:,} are supported"
                )
        if self.experiment is not None:
            self.experiment.check(self)

    @property
    def input_names(self) -> list[str]:
        return [v.name for v in self.inputs]

    @property
    def output_names(self) -> list[str]:
        return [v.name for v in self.outputs]

    def input_index(self, name: str) -> int:
        try:
            return self.input_names.index(name)
        except ValueError:
            raise ModelError(
                f"{name!r} is not an input of model {self.name} "
                f"(inputs: {', '.join(self.input_names)})"
            ) from None

    def output_index(self, name: str) -> int:
        try:
            return self.output_names.index(name)
        except ValueError:
            raise ModelError(
                f"{name!r} is not an output of model {self.name} "
                f"(outputs: {', '.join(self.output_names)})"
            ) from None

    @property
    def u_op(self) -> np.ndarray:
        return np.array([v.op for v in self.inputs])

    @property
    def y_op(self) -> np.ndarray:
        return np.array([v.op for v in self.outputs])

    def with_G(self, G: TransferMatrix, name: str | None = None) -> ProcessModel:
        """The same variables with another transfer matrix (e.g. a mismatched plant)."""
        return ProcessModel(
            name=name or self.name,
            inputs=self.inputs,
            outputs=self.outputs,
            G=G,
            time_unit=self.time_unit,
            sample_time=self.sample_time,
            description=self.description,
            meta=dict(self.meta),
            experiment=self.experiment,
        )


def model_to_dict(model: ProcessModel) -> dict:
    """A plain, JSON-ready description of ``model`` (what data files carry as metadata).

    Returns
    -------
    dict
        ``name``, ``description``, ``time_unit``, ``sample_time``, ``inputs``,
        ``outputs`` and ``elements``, in plain Python types.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> list(model_to_dict(wood_berry()))
    ['name', 'description', 'time_unit', 'sample_time', 'inputs', 'outputs', 'elements']
    """

    def var(v: Variable) -> dict:
        return {
            "name": v.name,
            "unit": v.unit,
            "op": v.op,
            "low": v.low,
            "high": v.high,
            "description": v.description,
        }

    elements = []
    for i, j, e in model.G:
        if e is not None:
            d = {"output": model.outputs[i].name, "input": model.inputs[j].name}
            d.update(k=e.k, alpha=e.alpha, theta=e.theta)
            if len(e.parts) > 1:  # a sum: its parts, and which one k, alpha are
                d["parts"] = [{"k": p.k, "alpha": p.alpha, "theta": p.theta} for p in e.parts]
                d["reference"] = e.reference
            elements.append(d)
    return {
        "name": model.name,
        "description": model.description,
        "time_unit": model.time_unit,
        "sample_time": model.sample_time,
        "inputs": [var(v) for v in model.inputs],
        "outputs": [var(v) for v in model.outputs],
        "elements": elements,
    }


def model_differences(a: ProcessModel, b: ProcessModel, rtol: float = 1e-9) -> list[str]:
    """What differs between models ``a`` and ``b``, one phrase each (empty: the same).

    Names, time unit, sample time, variables and every element (k, α, θ to ``rtol``).

    Returns
    -------
    list of str
        One phrase per difference, e.g. ``"sample time 0.00277778 h, not 1 min"``.

    Examples
    --------
    >>> from mpmkit.models import mill, wood_berry
    >>> model_differences(mill(), mill())
    []
    >>> model_differences(mill(), wood_berry())[0]
    "name 'mill', not 'wood-berry'"
    """
    out = []
    if a.name != b.name:
        out.append(f"name {a.name!r}, not {b.name!r}")
    if a.time_unit != b.time_unit or not math.isclose(a.sample_time, b.sample_time, rel_tol=rtol):
        out.append(
            f"sample time {a.sample_time:g} {a.time_unit}, not {b.sample_time:g} {b.time_unit}"
        )
    if a.input_names != b.input_names or a.output_names != b.output_names:
        out.append(
            f"variables {', '.join(a.input_names)} → {', '.join(a.output_names)}, not "
            f"{', '.join(b.input_names)} → {', '.join(b.output_names)}"
        )
        return out
    for i, j, e in a.G:
        f = b.G[i, j]
        name = f"{a.outputs[i].name}/{a.inputs[j].name}"
        if (e is None) != (f is None):
            out.append(f"element {name} {'absent' if e is None else 'present'} in the file")
        elif e is not None and (
            len(e.parts) != len(f.parts)
            or getattr(e, "reference", 0) != getattr(f, "reference", 0)
            or not all(
                math.isclose(x, y, rel_tol=rtol, abs_tol=1e-300)
                for p, q in zip(e.parts, f.parts, strict=True)
                for x, y in ((p.k, q.k), (p.alpha, q.alpha), (p.theta, q.theta))
            )
        ):
            out.append(
                f"element {name}: k={e.k:.4g}, α={e.alpha:.4g}, θ={e.theta:.4g} in the file, "
                f"k={f.k:.4g}, α={f.alpha:.4g}, θ={f.theta:.4g} given"
            )
    return out


def model_from_dict(d: dict) -> ProcessModel:
    """Inverse of `model_to_dict`; raises `ModelError` naming what is missing or wrong.

    Returns
    -------
    ProcessModel
        The model ``d`` describes.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> model_from_dict(model_to_dict(wood_berry())) == wood_berry()
    True
    """
    from mpmkit.models._element import Element, SumElement

    try:
        inputs = tuple(Variable(**v) for v in d["inputs"])
        outputs = tuple(Variable(**v) for v in d["outputs"])
        names_in = [v.name for v in inputs]
        names_out = [v.name for v in outputs]
        rows: list[list[Element | None]] = [[None] * len(inputs) for _ in outputs]
        for e in d["elements"]:
            i, j = names_out.index(e["output"]), names_in.index(e["input"])
            if "parts" in e:
                rows[i][j] = SumElement(
                    [
                        Element(p["k"], p.get("alpha", 0.0), p.get("theta", 0.0))
                        for p in e["parts"]
                    ],
                    e.get("reference"),
                )
            else:
                rows[i][j] = Element(e["k"], e.get("alpha", 0.0), e.get("theta", 0.0))
        return ProcessModel(
            name=d["name"],
            inputs=inputs,
            outputs=outputs,
            G=TransferMatrix(rows),
            time_unit=d["time_unit"],
            sample_time=float(d["sample_time"]),
            description=d.get("description", ""),
        )
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ModelError):
            raise
        raise ModelError(f"model description is incomplete or wrong: {exc!r}") from None
