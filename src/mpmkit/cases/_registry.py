"""The case studies as a registry: each folder of `mpmkit.cases` is one plant.

A folder's ``__init__`` defines ``CASE``, a `Case`: the models it brings (by the name a
user types), its mismatch scenarios, and, for a plant that is not its model, a
`PlantCase`. `cases` finds the folders (`pkgutil.iter_modules`), so adding a plant is one
new folder; every name a user types (``--model mill``, ``--scenario paper``, ``--plant
nonlinear-mill``) resolves here.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cache

__all__ = ["Case", "PlantCase", "cases", "find_model", "find_plant", "find_scenario"]


@dataclass(frozen=True)
class PlantCase:
    """A plant the simulator runs that is not its controller's model (a nonlinear one).

    Parameters
    ----------
    name : str
        The name a user types (``--plant``).
    model : str
        The name of its controller's model (a model of some case).
    step_tests : callable
        ``step_tests(template)`` → the step-test record of the plant (template: a model
        to fit, or None for the plant's own).
    measurement_delays : callable
        ``measurement_delays()`` → the plant's analyser dead times per CV, model time
        unit.
    model_file : callable
        ``model_file(identification)`` → the text of the identified model's file.

    Examples
    --------
    >>> PlantCase("p", "m", None, {}, None).model
    'm'
    """

    name: str
    model: str
    step_tests: Callable
    measurement_delays: Callable[[], Mapping[str, float]]
    model_file: Callable


@dataclass(frozen=True)
class Case:
    """One case study: its models, scenarios and plants by the names users type.

    Parameters
    ----------
    name : str
        The case's name (its folder's).
    description : str
        One line.
    models : mapping of str to callable
        Model name → a function returning the `ProcessModel` (carrying its experiment
        defaults: dither, step, scenario, MPC tuning).
    scenarios : mapping of str to callable
        Scenario name → a function returning the `Scenario`.
    plants : tuple of PlantCase
        Plants other than a model.
    own_draw : tuple of str
        Models whose campaigns draw from the case's own uncertainty (the mill's eq. 18)
        rather than a generic spread of their channels.
    default_for : callable, optional
        ``default_for(model)`` → the scenario of a run of a model that names none (None:
        not this case's).

    Examples
    --------
    >>> Case("c", "a case").models
    {}
    """

    name: str
    description: str
    models: Mapping[str, Callable] = field(default_factory=dict)
    scenarios: Mapping[str, Callable] = field(default_factory=dict)
    plants: tuple[PlantCase, ...] = ()
    own_draw: tuple[str, ...] = ()
    default_for: Callable | None = None


@cache
def cases() -> tuple[Case, ...]:
    """Every case study: the ``CASE`` of each folder under `mpmkit.cases`, in name order.

    Returns
    -------
    tuple of Case
        The cases found.

    Examples
    --------
    >>> "mill" in [c.name for c in cases()]
    True
    """
    package = importlib.import_module("mpmkit.cases")
    found = []
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
        if info.ispkg and not info.name.startswith("_"):
            found.append(importlib.import_module(f"mpmkit.cases.{info.name}").CASE)
    return tuple(found)


def _lookup(kind: str, name: str):
    for case in cases():
        table = getattr(case, kind)
        if kind == "plants":
            table = {p.name: p for p in table}
        if name in table:
            return table[name]
    return None


def find_model(name: str) -> Callable | None:
    """The factory of the model a case brings under ``name`` (None: no case's).

    Returns
    -------
    callable or None
        A function returning the `ProcessModel`.

    Examples
    --------
    >>> find_model("wood-berry")().name
    'wood-berry'
    """
    return _lookup("models", name)


def find_scenario(name: str) -> Callable | None:
    """The factory of the scenario a case brings under ``name`` (None: no case's).

    Returns
    -------
    callable or None
        A function returning the `Scenario`.

    Examples
    --------
    >>> find_scenario("paper")().name
    'paper'
    """
    return _lookup("scenarios", name)


def find_plant(name: str) -> PlantCase | None:
    """The plant a case brings under ``name`` (None: no case's).

    Returns
    -------
    PlantCase or None
        The plant.

    Examples
    --------
    >>> find_plant("nonlinear-mill").model
    'mill-2013'
    """
    return _lookup("plants", name)
