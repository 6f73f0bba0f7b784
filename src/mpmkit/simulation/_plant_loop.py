"""The MPC on a plant that is not its model: the nonlinear 2013 grinding circuit.

The controller is the same (`MPC`, its fused step with the plant's part left empty,
`MPC.external_loop`); each sample the circuit integrates its ODE with the MVs held
(`MillPlant.step`) and returns its measured CVs, to which the sensor noise is added. The
circuit's physics may change as a physical scenario says (harder ore, worn liners).
"""

from __future__ import annotations

import sys
import time as _time

import numpy as np
from tqdm import tqdm

from mpmkit.control import MPC, MPCTuning
from mpmkit.errors import SettingsError
from mpmkit.models import ProcessModel, convert_time, mill_2013
from mpmkit.plants import MILL_PLANT_INPUTS, MILL_PLANT_OUTPUTS, MillPlant, PhysicalScenario

__all__ = ["PLANTS", "run_on_plant"]

#: Plants the simulator can run besides the model itself, and their default model.
PLANTS = {"nonlinear-mill": mill_2013}


def check_plant(plant: str, model: ProcessModel) -> None:
    """`SettingsError` unless ``plant`` is known and ``model`` has its variables."""
    if plant not in PLANTS:
        raise SettingsError(
            f"plant {plant!r} is not one of {', '.join(PLANTS)}", parameter="plant"
        )
    if tuple(model.input_names) != MILL_PLANT_INPUTS or (
        tuple(model.output_names) != MILL_PLANT_OUTPUTS
    ):
        raise SettingsError(
            f"plant {plant} has MVs {', '.join(MILL_PLANT_INPUTS)} and CVs "
            f"{', '.join(MILL_PLANT_OUTPUTS)}; model {model.name} has "
            f"{', '.join(model.input_names)} and {', '.join(model.output_names)}",
            parameter="model",
        )
    if convert_time(model.sample_time, model.time_unit, "h") > 2 / 60:
        raise SettingsError(
            f"model {model.name}: a sample time over 2 min is too long for the circuit's "
            "explicit integration",
            parameter="model",
        )


def run_on_plant(
    model: ProcessModel,
    tuning: MPCTuning,
    physical: PhysicalScenario,
    r: np.ndarray,
    v: np.ndarray,
    progress: bool = False,
):
    """(loop result, wall seconds, the circuit's true CVs) of the MPC on ``model``
    driving the circuit of ``physical`` for set-points ``r`` and noise ``v`` (deviation)."""
    n = r.shape[0]
    h = convert_time(model.sample_time, model.time_unit, "h")
    plant = MillPlant(physical.circuit, sample_time=h)
    t = np.arange(n) * h
    schedule = physical.parameters(t)
    u_op, y_op = model.u_op, model.y_op
    step = [0]

    def measure(du: np.ndarray) -> np.ndarray:
        k = step[0]
        if schedule is not None:
            plant.set_parameters(schedule[k])
        step[0] = k + 1
        return plant.step(np.maximum(du + u_op, 0.0)) - y_op

    loop = MPC(model, tuning).external_loop()
    bar = tqdm(
        total=n, unit="step", desc="simulate", disable=not progress, file=sys.stderr, leave=False
    )
    wall = _time.perf_counter()
    res = loop.run_plant(
        r, measure, v, progress=(lambda k: bar.update(k - bar.n)) if progress else None
    )
    wall = _time.perf_counter() - wall
    bar.update(n - bar.n)
    bar.close()
    return res, wall
