"""The nonlinear mill: the le Roux (2013) grinding circuit as an ODE plant
(`mpmkit.plants.Mill2013`), the MPC's model of it identified from step tests
(``mill-2013``), its physical scenarios (`mpmkit.plants.load_physical`) and the
identification recipe (`mpmkit.identification.step_tests`, the analysers' delays)."""

from __future__ import annotations

from mpmkit.cases._registry import Case, PlantCase

__all__ = ["CASE", "measurement_delays", "mill_2013", "model_file", "step_tests"]


def mill_2013():
    """The MPC's model of the circuit at Survey 3 (`mpmkit.models.mill_2013`).

    Returns
    -------
    ProcessModel
        The identified model, with its MPC tuning.

    Examples
    --------
    >>> mill_2013().name
    'mill-2013'
    """
    from mpmkit.models import mill_2013 as model

    return model()


def step_tests(template=None):
    """One step test per MV on the circuit at Survey 3 (`mpmkit.identification.step_tests`).

    Returns
    -------
    Record
        The noise-free step tests, a segment each.

    Examples
    --------
    >>> step_tests.__name__  # integrating the circuit takes seconds
    'step_tests'
    """
    from mpmkit.identification import step_tests as run

    return run(template=template)


def model_file(idn) -> str:
    """The identified model's file, as the built-in ``mill-2013`` is written.

    Returns
    -------
    str
        The TOML text, with its MPC tuning and how it was made.

    Examples
    --------
    >>> model_file.__name__
    'model_file'
    """
    from mpmkit.identification import mill_2013_file

    return mill_2013_file(idn)


def measurement_delays() -> dict[str, float]:
    """The circuit's analyser dead times, h (PSE and JT 1 min): taken out of a fit.

    Returns
    -------
    dict of str to float
        CV → dead time.

    Examples
    --------
    >>> measurement_delays()["PSE"] * 60
    1.0
    """
    from mpmkit.identification import MEASUREMENT_DELAYS

    return dict(MEASUREMENT_DELAYS)


CASE = Case(
    name="nonlinear_mill",
    description="le Roux (2013) grinding circuit as an ODE plant, under mill-2013",
    models={"mill-2013": mill_2013},
    plants=(PlantCase("nonlinear-mill", "mill-2013", step_tests, measurement_delays, model_file),),
)
