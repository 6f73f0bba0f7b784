"""The Wood–Berry distillation column (Wood & Berry 1973): the 2×2 model with dead times,
its dither, step and MPC tuning (carried by the model, `ProcessModel.experiment`) and the
``wood-berry-drift`` mismatch scenario."""

from __future__ import annotations

from mpmkit.cases._registry import Case

__all__ = ["CASE", "wood_berry", "wood_berry_drift"]


def wood_berry():
    """The Wood–Berry column model (`mpmkit.models.wood_berry`).

    Returns
    -------
    ProcessModel
        Rows XD, XB (mol %); columns R, S (lb/min); time in minutes.

    Examples
    --------
    >>> wood_berry().input_names
    ['R', 'S']
    """
    from mpmkit.models import wood_berry as model

    return model()


def wood_berry_drift():
    """The column drifted: XD/R gain × 1.3, XB/R delay + 2 min, XB/S time constant × 1.4.

    Returns
    -------
    Scenario
        The ``wood-berry-drift`` scenario.

    Examples
    --------
    >>> wood_berry_drift().name
    'wood-berry-drift'
    """
    from mpmkit.models import WOOD_BERRY_DESCRIPTION, WOOD_BERRY_DRIFT
    from mpmkit.simulation import ChannelMismatch, Scenario

    channels = tuple(
        ChannelMismatch(out, inp, **mult) for (out, inp), mult in WOOD_BERRY_DRIFT.items()
    )
    return Scenario("wood-berry-drift", channels, WOOD_BERRY_DESCRIPTION)


CASE = Case(
    name="wood_berry",
    description="Wood-Berry methanol-water distillation column (Wood & Berry 1973)",
    models={"wood-berry": wood_berry},
    scenarios={"wood-berry-drift": wood_berry_drift},
)
