"""A tiny test plant: two tanks in a row, 2×2 first order plus dead time, time in minutes,
with a ``tiny-drift`` mismatch (Y1/U1 gain × 1.3, Y2/U2 delay + 2 min). It shows that a
plant is one folder: nothing outside it names it."""

from __future__ import annotations

from mpmkit.cases._registry import Case

__all__ = ["CASE", "tiny", "tiny_drift"]

#: (gain, time constant, delay) per (output, input), minutes.
_ELEMENTS = {
    ("Y1", "U1"): (2.0, 5.0, 1.0),
    ("Y1", "U2"): (0.5, 8.0, 2.0),
    ("Y2", "U1"): (0.8, 6.0, 3.0),
    ("Y2", "U2"): (1.5, 4.0, 1.0),
}


def tiny():
    """The tiny plant's model: 2×2 first order plus dead time, sample time 1 min.

    Returns
    -------
    ProcessModel
        Rows Y1, Y2; columns U1, U2; with its dither, step and ``tiny-drift`` scenario.

    Examples
    --------
    >>> tiny().output_names
    ['Y1', 'Y2']
    """
    from mpmkit.models import Element, ExperimentDefaults, ProcessModel, TransferMatrix, Variable

    inputs = (Variable("U1", "%", 50.0, 0.0, 100.0, "valve 1"),
              Variable("U2", "%", 50.0, 0.0, 100.0, "valve 2"))  # fmt: skip
    outputs = (Variable("Y1", "m", 5.0, 0.0, 10.0, "level 1"),
               Variable("Y2", "m", 5.0, 0.0, 10.0, "level 2"))  # fmt: skip
    G = TransferMatrix(
        [[Element.fotd(*_ELEMENTS[(y.name, u.name)]) for u in inputs] for y in outputs]
    )
    experiment = ExperimentDefaults(
        dither={"Y1": 0.05, "Y2": 0.05}, step_cv="Y1", step_to=6.0, scenario="tiny-drift"
    )
    return ProcessModel("tiny", inputs, outputs, G, "min", 1.0, "two tanks, 2x2 FOPDT",
                        experiment=experiment)  # fmt: skip


def tiny_drift():
    """The tiny plant drifted: Y1/U1 gain × 1.3, Y2/U2 delay + 2 min.

    Returns
    -------
    Scenario
        The ``tiny-drift`` scenario.

    Examples
    --------
    >>> [c.output + "/" + c.input for c in tiny_drift().channels]
    ['Y1/U1', 'Y2/U2']
    """
    from mpmkit.simulation import ChannelMismatch, Scenario

    channels = (ChannelMismatch("Y1", "U1", gain=1.3),
                ChannelMismatch("Y2", "U2", delay_shift=2.0))  # fmt: skip
    return Scenario("tiny-drift", channels, "Y1/U1 gain x 1.3, Y2/U2 delay + 2 min")


CASE = Case(
    name="tiny",
    description="two tanks, 2x2 first order plus dead time (a test plant)",
    models={"tiny": tiny},
    scenarios={"tiny-drift": tiny_drift},
)
