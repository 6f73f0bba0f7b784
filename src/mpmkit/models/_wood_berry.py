"""The Wood–Berry distillation column: a second built-in plant, 2×2 with dead times of
several samples, time in minutes (Wood & Berry 1973, methanol–water column).

    ⎡XD⎤   ⎡ 12.8 e^{-s}/(16.7s+1)   −18.9 e^{-3s}/(21s+1)  ⎤ ⎡R⎤
    ⎣XB⎦ = ⎣ 6.6 e^{-7s}/(10.9s+1)   −19.4 e^{-3s}/(14.4s+1)⎦ ⎣S⎦

XD, XB: top and bottom compositions, mol % methanol; R, S: reflux and steam flows, lb/min.
At the 1 min sample time the delays are 1, 3, 7 and 3 samples.

- `wood_berry`: the model, carrying its experiment defaults (`WOOD_BERRY_EXPERIMENT`: dither
  σ per CV, a 1 mol % XD step, and the MPC tuning `WOOD_BERRY_MPC`);
- `WOOD_BERRY_DRIFT`: the built-in mismatch scenario ``wood-berry-drift`` (built by
  `mpmkit.simulation`): XD/R gain × 1.3, XB/R delay + 2 min, XB/S time constant × 1.4.
"""

from __future__ import annotations

from mpmkit.models._element import Element
from mpmkit.models._matrix import TransferMatrix
from mpmkit.models._process import ExperimentDefaults, ProcessModel, Variable

__all__ = [
    "WOOD_BERRY_DESCRIPTION",
    "WOOD_BERRY_DITHER",
    "WOOD_BERRY_DRIFT",
    "WOOD_BERRY_EXPERIMENT",
    "WOOD_BERRY_MPC",
    "WOOD_BERRY_SAMPLE_TIME",
    "wood_berry",
]

#: Sample time, minutes: every delay a whole number of samples (1, 3, 7, 3).
WOOD_BERRY_SAMPLE_TIME = 1.0

#: (gain, time constant, delay) per (output, input), minutes (Wood & Berry 1973).
_ELEMENTS = {
    ("XD", "R"): (12.8, 16.7, 1.0),
    ("XD", "S"): (-18.9, 21.0, 3.0),
    ("XB", "R"): (6.6, 10.9, 7.0),
    ("XB", "S"): (-19.4, 14.4, 3.0),
}

#: Dither σ per CV, mol %: about 1 % and 2 % of the CV ranges.
WOOD_BERRY_DITHER = {"XD": 0.1, "XB": 0.05}

#: MPC tuning (`mpmkit.control.MPCTuning` keywords): a 40-sample prediction horizon covers
#: the 7 min delay and about two of the ~20 min time constants; 5 moves; move weights 1
#: (of range², ten times the generic default) for robustness. A 1 mol % XD set-point step
#: settles within 5 % in 17 min without overshoot on the model, and in 9 min with 5 %
#: overshoot on the ``wood-berry-drift`` plant; neither oscillates.
WOOD_BERRY_MPC = {"horizon": 40, "control_horizon": 5, "r": [1.0, 1.0]}

#: The column's experiments: that dither, XD set-point 96 → 97 mol %, the tuning, and
#: ``wood-berry-drift`` as the scenario of a run that names none.
WOOD_BERRY_EXPERIMENT = ExperimentDefaults(
    dither=WOOD_BERRY_DITHER,
    step_cv="XD",
    step_to=97.0,
    mpc=WOOD_BERRY_MPC,
    scenario="wood-berry-drift",
)

#: The ``wood-berry-drift`` scenario: (output, input) → `ChannelMismatch` keywords.
WOOD_BERRY_DRIFT: dict[tuple[str, str], dict[str, float]] = {
    ("XD", "R"): {"gain": 1.3},
    ("XB", "R"): {"delay_shift": 2.0},
    ("XB", "S"): {"time_constant": 1.4},
}
WOOD_BERRY_DESCRIPTION = (
    "Wood-Berry column drifted: XD/R gain x 1.3, XB/R delay + 2 min, "
    "XB/S time constant x 1.4 (same static gain); XD/S exact"
)


def wood_berry() -> ProcessModel:
    """The Wood–Berry distillation column model, time in minutes, sample time 1 min.

    Rows (CVs) XD, XB (mol %); columns (MVs) R, S (lb/min).

    Returns
    -------
    ProcessModel
        The 2 × 2 column with its experiment defaults and MPC tuning.

    Examples
    --------
    >>> model = wood_berry()
    >>> model.output_names, model.sample_time, model.time_unit
    (['XD', 'XB'], 1.0, 'min')
    """
    outputs = (
        Variable("XD", "mol %", 96.0, 90.0, 99.5, "top (distillate) composition, methanol"),
        Variable("XB", "mol %", 0.5, 0.0, 3.0, "bottom composition, methanol"),
    )
    inputs = (
        Variable("R", "lb/min", 1.95, 0.5, 3.5, "reflux flow"),
        Variable("S", "lb/min", 1.71, 0.5, 3.0, "reboiler steam flow"),
    )
    G = TransferMatrix(
        [
            [Element.fotd(*_ELEMENTS[(y.name, u.name)]) for u in inputs]  # type: ignore[misc]
            for y in outputs
        ]
    )
    return ProcessModel(
        name="wood-berry",
        inputs=inputs,
        outputs=outputs,
        G=G,
        time_unit="min",
        sample_time=WOOD_BERRY_SAMPLE_TIME,
        description="Wood-Berry methanol-water distillation column (Wood & Berry 1973)",
        experiment=WOOD_BERRY_EXPERIMENT,
    )
