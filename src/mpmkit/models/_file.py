"""Model files (TOML): any n×m matrix of delayed first-order elements (or sums of them), with
its variables.

```toml
name = "mill"
time_unit = "h"            # unit of every pole, delay and gain rate
sample_time = 0.00277778   # optional, in time_unit

[[input]]                  # one table per MV, in column order
name = "CFF"
unit = "m³/h"
op = 400.0                 # operating point (the model works in deviations from it)
low = 0.0                  # limits
high = 800.0

[[output]]                 # one table per CV, in row order
name = "PSE"
...

[[element]]                # one table per non-zero channel (or per part), one of three forms:
output = "PSE"
input = "CFF"
k = -2.4e-4                # k e^{-θs}/(s + α)          (paper eq. 2b)
alpha = 0.5882
theta = 0.011
# or:  gain = …, time_constant = …, delay = …      K e^{-θs}/(τs + 1)
# or:  k = …, integrator = true, theta = …          k e^{-θs}/s
# two or more tables for the same channel are the parts of a sum Σ k_r e^{-θ_r s}/(s + α_r)
# (an inverse response, a lead, an integrator with a lag); its slowest part is the
# reference of the mismatch ratios unless one part says reference = true

[mpc]                      # optional MPC tuning (defaults: scaled by the ranges)
horizon = 20
control_horizon = 5

[columns]                  # optional map from data-file tags to model names
"FIC-101.PV" = "CFF"

[experiment]               # optional defaults of the set-point experiments
dither = { "PSE" = 0.001, "JT" = 0.001, "SLEV" = 0.1 }   # σ per CV, model units
step_cv = "JT"             # the CV a step moves, and its new set-point
step_to = 0.50
scenario = "paper"         # the mismatch scenario of a run that names none
```
Every error names the file and line.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from mpmkit.errors import ModelError
from mpmkit.models._element import Element, SumElement
from mpmkit.models._matrix import TransferMatrix
from mpmkit.models._mill import mill
from mpmkit.models._process import ExperimentDefaults, ProcessModel, Variable
from mpmkit.models._toml import TomlSource, dump_toml, load_builtin_or_file, toml_line
from mpmkit.models._units import TIME_UNITS
from mpmkit.models._wood_berry import wood_berry

__all__ = [
    "BUILTIN_MODELS",
    "MILL_2013_FILE",
    "MPC_KEYS",
    "ModelSpec",
    "load_model",
    "model_to_toml",
]

#: The nonlinear mill's identified model, shipped as a model file (`mill_2013`).
MILL_2013_FILE = Path(__file__).parent / "data" / "mill-2013.toml"


def mill_2013() -> ProcessModel:
    """The MPC's model of the nonlinear 2013 grinding circuit at Survey 3: identified from
    step tests of the circuit (`mpmkit.identification.identify_mill_2013`), time in hours,
    sample time 10 s.

    Returns
    -------
    ProcessModel
        The ``mill-2013`` model: CVs PSE, JT, SLEV; MVs CFF, MFO, SFW.

    Examples
    --------
    >>> model = mill_2013()
    >>> model.name, model.input_names
    ('mill-2013', ['CFF', 'MFO', 'SFW'])
    """
    return load_model(MILL_2013_FILE).tuned_model()


#: Built-in models by name: the grinding mill (paper eq. 2), the nonlinear mill's
#: identified model and the Wood–Berry column.
BUILTIN_MODELS = {"mill": mill, "mill-2013": mill_2013, "wood-berry": wood_berry}

_TOP = (
    "name",
    "description",
    "time_unit",
    "sample_time",
    "input",
    "output",
    "element",
    "mpc",
    "columns",
    "experiment",
    "tolerance",
)
_VAR = ("name", "unit", "op", "low", "high", "description")
_ELEM = (
    "output",
    "input",
    "k",
    "alpha",
    "theta",
    "gain",
    "time_constant",
    "delay",
    "integrator",
    "reference",
)
_EXPERIMENT = ("dither", "step_cv", "step_to", "scenario")
_MPC = ("horizon", "control_horizon", "q", "r", "rate_limits", "soft_constraints")


@dataclass(frozen=True)
class ModelSpec:
    """A model with what its file may add: MPC tuning (as keyword arguments) and a column map.

    Examples
    --------
    >>> spec = load_model("wood-berry")
    >>> spec.model.name, spec.mpc["horizon"], spec.columns
    ('wood-berry', 40, {})
    """

    model: ProcessModel
    mpc: dict = field(default_factory=dict)
    columns: dict[str, str] = field(default_factory=dict)
    source: str = ""
    #: line of each ``[mpc]`` key in the file, for error messages
    mpc_lines: dict[str, int] = field(default_factory=dict)
    #: the form each element was written in ("OUT/IN" → "gain", "k" or "integrator"; the
    #: parts of a sum joined by "+")
    forms: dict[str, str] = field(default_factory=dict)
    #: the file's ``[[tolerance]]`` bands: (output, input) → {key: value} as written, and
    #: where each table starts ("file:line"), for `mpmkit._bands.check_band`
    tolerances: dict[tuple[str, str], dict] = field(default_factory=dict)
    tolerance_where: dict[tuple[str, str], str] = field(default_factory=dict)

    def tuned_model(self) -> ProcessModel:
        """The model with the file's ``[mpc]`` as its experiments' MPC tuning (what a
        built-in model carries in `ExperimentDefaults.mpc`)."""
        exp = replace(self.model.experiment or ExperimentDefaults(), mpc=dict(self.mpc))
        return replace(self.model, experiment=exp)


def _number(path: Path, text: str, table: str, index: int, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ModelError(
            f"{path}:{toml_line(text, table, index, key)}: "
            f"{key} = {value!r} is not a finite number"
        )
    return float(value)


def _element(path: Path, text: str, n: int, t: dict) -> Element:
    def num(key: str) -> float:
        return _number(path, text, "element", n, key, t[key])

    where = f"{path}:{toml_line(text, 'element', n, 'output')}"
    try:
        if "gain" in t or "time_constant" in t:
            for bad in ("k", "alpha", "integrator"):
                if bad in t:
                    raise ModelError(f"{bad!r} cannot be combined with gain/time_constant")
            if "time_constant" not in t or "gain" not in t:
                raise ModelError("the K/(τs+1) form needs both gain and time_constant")
            if num("gain") == 0:
                raise ModelError("gain = 0 is not an element; leave the channel out")
            return Element.fotd(
                num("gain"), num("time_constant"), num("delay") if "delay" in t else 0.0
            )
        if "k" not in t:
            raise ModelError("needs k (and alpha, theta), or gain and time_constant")
        theta = num("theta") if "theta" in t else (num("delay") if "delay" in t else 0.0)
        integrator = t.get("integrator", False)
        if not isinstance(integrator, bool):
            raise ModelError(
                f"{path}:{toml_line(text, 'element', n, 'integrator')}: integrator = "
                f"{integrator!r} must be true or false (without quotes)"
            )
        if integrator:
            if "alpha" in t:
                raise ModelError("an integrator has no alpha")
            return Element.integrator(num("k"), theta)
        return Element(num("k"), num("alpha") if "alpha" in t else 0.0, theta)
    except ModelError as exc:
        if str(exc).startswith(str(path)):
            raise  # already names its line
        raise ModelError(f"{where}: element {t.get('output')}/{t.get('input')}: {exc}") from None


def _variables(src: TomlSource, kind: str) -> tuple[Variable, ...]:
    path, text = src.path, src.text
    out = []
    for n, t in enumerate(src.doc[kind]):
        for key in t:
            if key not in _VAR:
                raise ModelError(
                    f"{path}:{toml_line(text, kind, n, key)}: unknown key {key!r} in {kind} "
                    f"{n + 1} (allowed: {', '.join(_VAR)})"
                )
        for key in ("name", "op", "low", "high"):
            if key not in t:
                raise ModelError(
                    f"{path}:{toml_line(text, kind, n, 'name')}: {kind} {n + 1} needs {key}"
                )
        try:
            out.append(
                Variable(
                    name=str(t["name"]),
                    unit=str(t.get("unit", "")),
                    op=_number(path, text, kind, n, "op", t["op"]),
                    low=_number(path, text, kind, n, "low", t["low"]),
                    high=_number(path, text, kind, n, "high", t["high"]),
                    description=str(t.get("description", "")),
                )
            )
        except ModelError as exc:
            if str(exc).startswith(str(path)):
                raise
            raise ModelError(f"{path}:{toml_line(text, kind, n, 'name')}: {exc}") from None
    return tuple(out)


def _elements(
    src: TomlSource, in_names: list[str], out_names: list[str]
) -> list[list[Element | None]]:
    path, text = src.path, src.text
    rows: list[list[Element | None]] = [[None] * len(in_names) for _ in out_names]
    parts: dict[tuple[int, int], list[tuple[int, Element, bool]]] = {}
    for n, t in enumerate(src.doc["element"]):
        for key in t:
            if key not in _ELEM:
                raise ModelError(
                    f"{path}:{toml_line(text, 'element', n, key)}: unknown key {key!r} in element "
                    f"{n + 1} (allowed: {', '.join(_ELEM)})"
                )
        for key, names in (("output", out_names), ("input", in_names)):
            if t.get(key) not in names:
                raise ModelError(
                    f"{path}:{toml_line(text, 'element', n, key)}: element {n + 1}: {key} "
                    f"{t.get(key)!r} is not one of {', '.join(names)}"
                )
        i, j = out_names.index(t["output"]), in_names.index(t["input"])
        ref = t.get("reference", False)
        if not isinstance(ref, bool):
            raise ModelError(
                f"{path}:{toml_line(text, 'element', n, 'reference')}: reference = {ref!r} "
                "must be true or false (without quotes)"
            )
        parts.setdefault((i, j), []).append((n, _element(path, text, n, t), ref))
    for (i, j), ps in parts.items():
        refs = [r for r, (_, _, ref) in enumerate(ps) if ref]
        where = f"{path}:{toml_line(text, 'element', ps[-1][0], 'output')}"
        name = f"{out_names[i]}/{in_names[j]}"
        if len(refs) > 1 or (refs and len(ps) == 1):
            raise ModelError(
                f"{where}: element {name}: reference = true belongs on exactly one part of a "
                f"sum ({len(ps)} part(s), {len(refs)} marked)"
            )
        if len(ps) == 1:
            rows[i][j] = ps[0][1]
        else:
            rows[i][j] = SumElement([e for _, e, _ in ps], refs[0] if refs else None)
    return rows


def _timing(src: TomlSource) -> tuple[str, float]:
    """(time_unit, sample_time) of the file."""
    path, doc = src.path, src.doc
    time_unit = str(doc.get("time_unit", ""))
    if not time_unit:
        raise ModelError(f'{path}: needs time_unit (e.g. "h", "min", "s")')
    if time_unit not in TIME_UNITS:
        raise ModelError(
            f"{path}:{src.line(None, 0, 'time_unit')}: time_unit = {time_unit!r} is not a "
            f"time unit the tool knows ({', '.join(TIME_UNITS)})"
        )
    sample_time = doc.get("sample_time")
    if sample_time is None:
        raise ModelError(f"{path}: needs sample_time (in {time_unit})")
    st = _number(path, src.text, None, 0, "sample_time", sample_time)  # type: ignore[arg-type]
    if st <= 0:
        raise ModelError(f"{path}:{src.line(None, 0, 'sample_time')}: sample_time must be > 0")
    return time_unit, st


def _mpc_and_columns(src: TomlSource, names: list[str]) -> tuple[dict, dict[str, str]]:
    path, doc = src.path, src.doc
    mpc = dict(doc.get("mpc", {}))
    for key in mpc:
        if key not in _MPC:
            raise ModelError(
                f"{path}:{src.line('mpc', 0, key)}: unknown key {key!r} in [mpc] "
                f"(allowed: {', '.join(_MPC)})"
            )
    columns = {str(k): str(v) for k, v in dict(doc.get("columns", {})).items()}
    for tag, name in columns.items():
        if name not in names and not name.endswith("_SP"):
            raise ModelError(
                f"{path}:{src.line('columns', 0, tag)}: column {tag!r} maps to {name!r}, "
                "which is not a variable of the model"
            )
    return mpc, columns


def _experiment(src: TomlSource) -> ExperimentDefaults | None:
    """The optional ``[experiment]`` table: default dither σ per CV and set-point step."""
    if "experiment" not in src.doc:
        return None
    t = dict(src.doc["experiment"])
    for key in t:
        if key not in _EXPERIMENT:
            raise ModelError(
                f"{src.path}:{src.line('experiment', 0, key)}: unknown key {key!r} in "
                f"[experiment] (allowed: {', '.join(_EXPERIMENT)})"
            )
    try:
        dither = {str(k): float(v) for k, v in dict(t.get("dither", {})).items()}
        step_to = None if "step_to" not in t else float(t["step_to"])
    except (TypeError, ValueError):
        raise ModelError(
            f"{src.path}:{src.line('experiment', 0, 'dither')}: [experiment] dither and "
            "step_to must be numbers"
        ) from None
    step_cv = None if "step_cv" not in t else str(t["step_cv"])
    scenario = None if "scenario" not in t else str(t["scenario"])
    return ExperimentDefaults(dither=dither, step_cv=step_cv, step_to=step_to, scenario=scenario)


def load_model(spec: str | Path) -> ModelSpec:
    """A built-in model by name (``mill``, ``wood-berry``) or a TOML model file.

    A built-in model's ``mpc`` is its case study's tuning (`ExperimentDefaults.mpc`).

    Returns
    -------
    ModelSpec
        The model, the file's ``[mpc]`` tuning (keyword arguments of
        `mpmkit.control.MPCTuning`) and its ``[columns]`` map from tags to variable names.

    Examples
    --------
    >>> spec = load_model("mill")
    >>> spec.model.output_names
    ['PSE', 'JT', 'SLEV']
    """
    src = load_builtin_or_file(spec, BUILTIN_MODELS, "model", ModelError)
    if not isinstance(src, TomlSource):
        model = src()
        mpc = dict(model.experiment.mpc) if model.experiment else {}
        return ModelSpec(model, mpc=mpc, source=str(spec))
    path, doc = src.path, src.doc
    src.check_top(_TOP, ModelError)
    for key in ("input", "output", "element"):
        if not isinstance(doc.get(key), list) or not doc[key]:
            raise ModelError(f"{path}: needs at least one [[{key}]] table")
    inputs, outputs = _variables(src, "input"), _variables(src, "output")
    in_names = [v.name for v in inputs]
    out_names = [v.name for v in outputs]
    rows = _elements(src, in_names, out_names)
    time_unit, st = _timing(src)
    mpc, columns = _mpc_and_columns(src, in_names + out_names)
    experiment = _experiment(src)
    model = ProcessModel(
        name=str(doc.get("name", path.stem)),
        inputs=inputs,
        outputs=outputs,
        G=TransferMatrix(rows),
        time_unit=time_unit,
        sample_time=st,
        description=str(doc.get("description", "")),
        experiment=experiment,
    )
    lines = {k: line for k in mpc if (line := src.line("mpc", 0, k)) is not None}
    forms: dict[str, str] = {}
    for t in doc["element"]:
        form = "gain" if "gain" in t else ("integrator" if t.get("integrator") else "k")
        name = f"{t['output']}/{t['input']}"
        forms[name] = f"{forms[name]}+{form}" if name in forms else form
    bands, where = _tolerance_tables(src, in_names, out_names)
    return ModelSpec(model, mpc, columns, str(path), lines, forms, bands, where)


def _tolerance_tables(src: TomlSource, in_names, out_names) -> tuple[dict, dict]:
    """The ``[[tolerance]]`` tables: a channel of the model each, its bands as written."""
    tables = src.doc.get("tolerance", [])
    if not isinstance(tables, list):
        raise ModelError(f"{src.path}: tolerance must be [[tolerance]] tables")
    bands, where = {}, {}
    for n, t in enumerate(tables):
        at = f"{src.path}:{src.line('tolerance', n, 'output') or '?'}"
        out, inp = t.get("output"), t.get("input")
        if out not in out_names or inp not in in_names:
            raise ModelError(
                f"{at}: [[tolerance]] needs output and input of the model (CVs "
                f"{', '.join(out_names)}; MVs {', '.join(in_names)}), got {out!r}/{inp!r}"
            )
        bands[out, inp] = {k: v for k, v in t.items() if k not in ("output", "input")}
        where[out, inp] = f"{at}: [[tolerance]] {out}/{inp}"
    return bands, where


#: The ``[mpc]`` keys: (comment, default shown when the file sets none).
MPC_KEYS = {
    "horizon": ("prediction horizon N_P, samples (1 to 2,000)", 20),
    "control_horizon": ("control horizon N_C, samples (1 to 200, at most horizon)", 5),
    "q": ("CV tracking weights, one per CV, before 1/range² scaling (default 1)", None),
    "r": ("MV move weights, one per MV, > 0, before 1/range² scaling (default 0.1)", None),
    "rate_limits": ("largest |Δu| per sample, one per MV, engineering units (default none)", None),
    "soft_constraints": ("keep the CV limits as soft constraints (default true)", True),
}


def _num(x: float) -> float:
    """``x`` to 15 significant digits: what k/α rounding leaves of the number written
    (``-0.05``, not ``-0.049999999999999996``), read back within 1e-15."""
    return float(f"{x:.15g}")


def _element_tables(model: ProcessModel, i: int, j: int, e: Element, form: str) -> list[dict]:
    """The ``[[element]]`` tables of channel (i, j): one, or one per part of a sum."""
    if len(e.parts) > 1:
        forms = form.split("+")
        forms = forms if len(forms) == len(e.parts) else [forms[0]] * len(e.parts)
        default = SumElement(e.parts).reference
        out = []
        for r, (p, f) in enumerate(zip(e.parts, forms, strict=True)):
            (table,) = _element_tables(model, i, j, p, f)
            if r == e.reference and r != default:
                table["reference"] = True
            out.append(table)
        return out
    table: dict = {"output": model.outputs[i].name, "input": model.inputs[j].name}
    if form == "gain" and e.alpha > 0:
        table |= {"gain": _num(e.static_gain), "time_constant": _num(e.time_constant)}
    elif e.alpha == 0:
        table |= {"k": e.k, "integrator": True}
    else:
        table |= {"k": e.k, "alpha": e.alpha}
    table["delay" if form == "gain" and e.alpha > 0 else "theta"] = e.theta
    return [table]


def _model_comments(model: ProcessModel, mpc: dict) -> list[str]:
    """The header of a model file: what each part is, the ``[mpc]`` keys it leaves out."""
    u = model.time_unit
    out = [
        f"mpmkit model file: {model.description or model.name}",
        f"time_unit: the unit of every pole, delay and rate; sample_time in {u}",
        "input: the MVs (columns of G), output: the CVs (rows of G); op: operating point",
        "element: k, alpha, theta for k e^{-theta s}/(s + alpha); gain (static gain K),",
        "time_constant (τ), delay for K e^{-theta s}/(tau s + 1); k, integrator = true,",
        f"theta for k e^{{-theta s}}/s; times in {u}, poles in 1/{u}, integrator gains per {u};",
        "several tables for one channel are the parts of a sum, reference = true the part",
        "the mismatch ratios refer to",
    ]
    if model.experiment is not None:
        out += [
            "experiment: defaults of the set-point experiments (dither: σ per CV, model",
            "units; step_to in engineering units; scenario: when a run names none)",
        ]
    out.append("mpc: MPC tuning; every key is optional")
    for key, (comment, default) in MPC_KEYS.items():
        if mpc.get(key) is None:
            shown = "[...]" if default is None else json.dumps(default)
            out.append(f"  {key} = {shown}   ({comment})")
        else:
            out.append(f"  {key}: {comment}")
    out += ["columns (optional): data-file tags → model names, e.g.", '  "FIC-101.PV" = "CFF"']
    return out


def _experiment_table(exp: ExperimentDefaults) -> dict:
    """The ``[experiment]`` table of ``exp`` (the keys it sets)."""
    table: dict = {}
    if exp.dither:
        table["dither"] = dict(exp.dither)
    for key in ("step_cv", "step_to", "scenario"):
        if getattr(exp, key) is not None:
            table[key] = getattr(exp, key)
    return table


def model_to_toml(
    model: ProcessModel,
    mpc: dict | None = None,
    columns: dict[str, str] | None = None,
    forms: dict[str, str] | None = None,
) -> str:
    """The model as a model file (a template to copy: its header says what each part is).

    Parameters
    ----------
    model
        The model written.
    mpc, columns
        The file's ``[mpc]`` and ``[columns]`` tables (none: the header shows the defaults).
    forms
        The form each element was written in (`ModelSpec.forms`; default k/α/θ), so a file
        shown reads back as written.

    Returns
    -------
    str
        The model file's text: `load_model` reads it back as ``model``.

    Examples
    --------
    >>> import tomllib
    >>> from mpmkit.models import mill
    >>> doc = tomllib.loads(model_to_toml(mill(), mpc={"horizon": 30}))
    >>> doc["name"], doc["element"][0]["k"], doc["mpc"]
    ('mill', -0.00024, {'horizon': 30})
    """
    mpc, forms = mpc or {}, forms or {}
    doc: dict = {
        "name": model.name,
        "description": model.description,
        "time_unit": model.time_unit,
        "sample_time": model.sample_time,
    }
    for kind, vars_ in (("input", model.inputs), ("output", model.outputs)):
        doc[kind] = [
            {"name": v.name, "unit": v.unit, "op": v.op, "low": v.low, "high": v.high}
            | {"description": v.description}
            for v in vars_
        ]
    doc["element"] = [
        table
        for i, j, e in model.G
        if e is not None
        for table in _element_tables(
            model, i, j, e, forms.get(f"{model.outputs[i].name}/{model.inputs[j].name}", "k")
        )
    ]
    if model.experiment is not None:
        doc["experiment"] = _experiment_table(model.experiment)
    doc["mpc"] = {key: mpc[key] for key in MPC_KEYS if mpc.get(key) is not None}
    if columns:
        doc["columns"] = dict(columns)
    return dump_toml(doc, _model_comments(model, mpc))
