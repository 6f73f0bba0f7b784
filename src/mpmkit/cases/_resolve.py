"""Names a user types, resolved through the case registry: models, scenarios, plants."""

from __future__ import annotations

import math

from mpmkit.cases._registry import PlantCase, cases, find_model, find_plant, find_scenario
from mpmkit.control import model_tuning
from mpmkit.errors import DataError, SettingsError

__all__ = [
    "DEFAULT_MODEL",
    "campaign_model",
    "default_scenario",
    "identified_file",
    "load_scenario",
    "model_spec",
    "model_tuning",
    "parse_columns",
    "plant_case",
    "read_data",
    "scenario_for",
    "simulate",
    "simulation_inputs",
    "write_corrected_model",
]

#: The model of a run that names none: the paper's case study.
DEFAULT_MODEL = "mill"


def model_spec(name: str):
    """A case's model by name (with its case-study MPC tuning), else a model file.

    Returns
    -------
    ModelSpec
        The model and what its file adds.

    Examples
    --------
    >>> model_spec("wood-berry").mpc["horizon"]
    40
    """
    from mpmkit.models import ModelSpec, load_model

    factory = find_model(name)
    if factory is None:
        return load_model(name)
    model = factory()
    mpc = dict(model.experiment.mpc) if model.experiment else {}
    return ModelSpec(model, mpc=mpc, source=str(name))


def default_scenario(model) -> str:
    """The scenario of a run of ``model`` that names none: its case study's
    (`ExperimentDefaults.scenario`), else the first case's that fits it, else ``none``.

    Returns
    -------
    str
        A scenario name.

    Examples
    --------
    >>> default_scenario(model_spec("mill").model)
    'paper'
    """
    exp = model.experiment
    if exp is not None and exp.scenario:
        return exp.scenario
    for case in cases():
        name = case.default_for(model) if case.default_for else None
        if name:
            return name
    return "none"


def scenario_for(name: str, model):
    """A case's scenario by name, else a scenario file, checked against ``model``.

    Returns
    -------
    Scenario
        The mismatch.

    Examples
    --------
    >>> scenario_for("paper", model_spec("mill").model).name
    'paper'
    """
    from mpmkit.simulation import check_scenario_file

    factory = find_scenario(name)
    if factory is None:
        return check_scenario_file(name, model)
    scenario = factory()
    scenario.check(model)
    return scenario


def plant_case(name: str) -> PlantCase:
    """The plant of a case by name, or `SettingsError` naming those there are.

    Returns
    -------
    PlantCase
        The plant.

    Examples
    --------
    >>> plant_case("nonlinear-mill").name
    'nonlinear-mill'
    """
    plant = find_plant(name)
    if plant is None:
        names = [p.name for c in cases() for p in c.plants]
        raise SettingsError(f"plant {name!r} is not one of {', '.join(names)}", parameter="plant")
    return plant


def simulation_inputs(model: str | None, scenario: str | None, plant: str | None):
    """The model (a `ModelSpec`) and the scenario of a run as typed: with a ``plant``, its
    model by default and a physical scenario (default ``none``); else the default model
    and its default scenario.

    Returns
    -------
    tuple of (ModelSpec, Scenario or PhysicalScenario)
        The controller's model and what the plant does.

    Examples
    --------
    >>> spec, scenario = simulation_inputs("wood-berry", None, None)
    >>> scenario.name
    'wood-berry-drift'
    """
    if plant is not None:
        from mpmkit.plants import load_physical
        from mpmkit.simulation import plant_model

        spec = model_spec(model or plant_case(plant).model)
        plant_model(plant, spec.model)
        return spec, load_physical(scenario or "none")
    spec = model_spec(model or DEFAULT_MODEL)
    return spec, scenario_for(scenario or default_scenario(spec.model), spec.model)


def identified_file(idn, spec, plant: PlantCase | None) -> str:
    """The model file of an identification: the plant's own form when a plant was
    step-tested, else the template file's ``[mpc]`` and element forms kept.

    Returns
    -------
    str
        The TOML text.

    Examples
    --------
    >>> identified_file.__name__
    'identified_file'
    """
    if plant is not None:
        return plant.model_file(idn)
    from mpmkit.models import model_to_toml

    forms = None if spec is None else spec.forms
    mpc = None if spec is None else spec.mpc
    return model_to_toml(idn.model, mpc=mpc, forms=forms)


def campaign_model(name: str):
    """The model a campaign over ``name`` runs on: None for a model whose case draws its
    own mismatches (the mill's eq. 18), else the model with its file's MPC tuning.

    Returns
    -------
    ProcessModel or None
        The model, or None for the case's own campaign.

    Examples
    --------
    >>> campaign_model("mill") is None
    True
    """
    if any(name in c.own_draw for c in cases()):
        return None
    return model_spec(name).tuned_model()


def write_corrected_model(
    path: str, pmr, spec, tuning: dict | None, force: bool = False, ranking=()
) -> str:
    """Write the corrected model file of a PMR diagnosis (`corrected_model_toml`): the
    ``[mpc]`` table of the model file given (``spec``), else the ``tuning`` the data file
    recorded (a model taken from the data keeps its controller). ``ranking``: the control
    answer's (output, input, recovery), most first: the channels are named in its order,
    with what correcting each recovers of the MPC's cost.

    Returns
    -------
    str
        ``wrote PATH: N channel(s) re-identified (…)``.

    Examples
    --------
    >>> write_corrected_model("m.toml", None, None, None)
    Traceback (most recent call last):
    mpmkit.errors.SettingsError: --write-model needs the PMR diagnosis (--method pmr or both)
    """
    from mpmkit.detection import corrected_model, corrected_model_toml
    from mpmkit.files import write_text_atomic

    if pmr is None:
        raise SettingsError("--write-model needs the PMR diagnosis (--method pmr or both)")
    mpc = spec.mpc if spec else {k: v for k, v in (tuning or {}).items() if v is not None}
    forms = {"columns": spec.columns, "forms": spec.forms} if spec else {}
    out = write_text_atomic(path, corrected_model_toml(pmr, mpc=mpc, **forms), force=force)
    _, changed = corrected_model(pmr)
    m = pmr.model
    recovers = {(o, i): r for o, i, r in ranking}
    pairs = [(m.outputs[i].name, m.inputs[j].name) for i, j in changed]
    pairs.sort(key=lambda p: -recovers.get(p, -math.inf))  # what matters most first
    names = ", ".join(
        f"{o}/{i}" + (_recovery_text(recovers[o, i]) if (o, i) in recovers else "")
        for o, i in pairs
    )
    return f"wrote {out}: {len(changed)} channel(s) re-identified ({names or 'none'})"


def read_data(path, spec, options: dict):
    """Read recorded data (a file, or a `mpmkit.data.SqlSource`) as the model file
    (``spec``, or None) maps it, the data layer's warnings kept as notes, and a historian
    export given the file's ``[mpc]`` (`mpmkit.diagnosis.add_model_tuning`).

    Returns
    -------
    tuple of (Record, list of str)
        The record and the data warnings it raised.

    Examples
    --------
    >>> read_data("no-such.csv", None, {})
    Traceback (most recent call last):
    mpmkit.errors.DataError: no-such.csv: no such file
    """
    import warnings

    from mpmkit.data import DataWarning, SqlSource, read_record, read_sql

    with warnings.catch_warnings(record=True) as notes:
        warnings.simplefilter("always", DataWarning)
        if isinstance(path, SqlSource):
            record = read_sql(path, **options)
        else:
            record = read_record(path, **options)
    from mpmkit.diagnosis import add_model_tuning

    return add_model_tuning(record, spec), [str(w.message) for w in notes]


def parse_columns(flags: list[str]) -> dict[str, str]:
    """The ``--column TAG=NAME`` map (the model file's ``[columns]`` is read as the default).

    Returns
    -------
    dict of str to str
        Tag → model variable.

    Examples
    --------
    >>> parse_columns(["FIC101=CFF"])
    {'FIC101': 'CFF'}
    """
    out = {}
    for item in flags:
        tag, sep, name = item.partition("=")
        if not sep or not tag or not name:
            raise DataError(f"--column {item!r}: expected TAG=NAME")
        out[tag] = name
    return out


def simulate(model=None, scenario=None, *args, **kwargs):
    """`mpmkit.simulation.simulate` with the case studies' defaults: with no ``model``, the
    plant's own model (``plant=…``) or the grinding mill (paper eq. 2); with no
    ``scenario``, the model's (`default_scenario`, a case's scenario that fits it).

    Returns
    -------
    Record
        What a historian would record.

    Examples
    --------
    >>> simulate(duration="1h", seed=1).meta["scenario"]["name"]
    'paper'
    """
    from mpmkit.simulation import simulate as run

    plant = kwargs.get("plant")
    if model is None:
        model = model_spec(plant_case(plant).model if plant else DEFAULT_MODEL).model
    if scenario is None and plant is None:
        scenario = default_scenario(model)
    return run(model, scenario, *args, **kwargs)


def load_scenario(spec):
    """A scenario by name, a case's (``paper``, ``wood-berry-drift``) or a built-in one
    (``none``), or a TOML file (`mpmkit.simulation.load_scenario`).

    Returns
    -------
    Scenario
        The mismatch.

    Examples
    --------
    >>> load_scenario("wood-berry-drift").channels[0].gain
    1.3
    """
    from mpmkit.simulation import load_scenario as load

    factory = find_scenario(spec) if isinstance(spec, str) else None
    return load(spec) if factory is None else factory()


def _recovery_text(r: float) -> str:
    return " restores the loop's stability" if math.isinf(r) else f" recovers {100 * r:.1f} %"
