"""The MPC on a plant that is not its model: the nonlinear 2013 grinding circuit.

The controller is the same (`MPC`, its fused step with the plant's part left empty,
`MPC.external_loop`); each sample the circuit integrates its ODE with the MVs held
(`MillPlant.step`) and returns its measured CVs, to which the sensor noise is added. The
circuit's physics may change as a physical scenario says (harder ore, worn liners).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mpmkit.control import MPC, LoopResult, MPCTuning
from mpmkit.errors import SettingsError
from mpmkit.models import ProcessModel, TransferMatrix, convert_time
from mpmkit.plants import (
    MILL_PLANT_INPUTS,
    MILL_PLANT_OUTPUTS,
    PHYSICAL_PLANTS,
    PLANT_MODELS,
    MillPlant,
    PhysicalScenario,
)

__all__ = ["plant_model", "plant_run"]


def plant_model(plant: str, model: ProcessModel | None = None) -> ProcessModel:
    """``model`` (default: the plant's own, `mpmkit.plants.PLANT_MODELS`) checked against
    ``plant``: `SettingsError` unless the plant is one the simulator runs
    (`mpmkit.plants.PHYSICAL_PLANTS`) and the model has its variables.

    Returns
    -------
    ProcessModel
        ``model``.

    Examples
    --------
    >>> plant_model("no-such-plant", None)
    Traceback (most recent call last):
    mpmkit.errors.SettingsError: plant 'no-such-plant' is not one of nonlinear-mill
    """
    if plant not in PHYSICAL_PLANTS:
        raise SettingsError(
            f"plant {plant!r} is not one of {', '.join(PHYSICAL_PLANTS)}", parameter="plant"
        )
    model = model or PLANT_MODELS[plant]()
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
    return model


def plant_run(
    model: ProcessModel,
    tuning: MPCTuning,
    physical: PhysicalScenario,
    r: np.ndarray,
    v: np.ndarray,
) -> Callable[[Callable[[int], None] | None], LoopResult]:
    """The run of the MPC on ``model`` driving the circuit of ``physical`` for set-points
    ``r`` and noise ``v`` (deviation variables), as a function of its progress callback.
    The circuit's parameters are set only at the samples where the scenario moves them."""
    h = convert_time(model.sample_time, model.time_unit, "h")
    plant = MillPlant(physical.circuit, sample_time=h)
    schedule = physical.parameters(np.arange(r.shape[0]) * h)
    moves = set() if schedule is None else set(np.flatnonzero(
        np.r_[True, np.any(np.diff(schedule, axis=0) != 0, axis=1)]
    ).tolist())  # fmt: skip
    u_op, y_op = model.u_op, model.y_op
    k = 0

    def measure(du: np.ndarray) -> np.ndarray:
        nonlocal k
        if k in moves:
            plant.set_parameters(schedule[k])
        k += 1
        return plant.step(np.maximum(du + u_op, 0.0)) - y_op

    loop = MPC(model, tuning).external_loop()
    return lambda progress: loop.run_plant(r, measure, v, progress=progress)


def varying_run(
    model: ProcessModel,
    tuning: MPCTuning,
    scenario,
    r: np.ndarray,
    v: np.ndarray,
) -> Callable[[Callable[[int], None] | None], LoopResult]:
    """The run of the MPC on ``model`` with a plant that changes during it (a `Scenario`
    whose channels start late or ramp in), as a function of its progress callback.

    The plant is the one before (`Scenario.initial`) plus, per changing channel (i, j),
    (G_after − G_before) acting on s(t)·u_j, with s its `ChannelMismatch.share`: the change
    acts on the MV as it is from its start on, through the channel's own dynamics (a gain
    change of an integrating channel changes its rate, not the level it has reached)."""
    ts = model.sample_time
    base = scenario.initial().plant(model).G
    before = base.realize(ts)
    final = scenario.plant(model).G
    t = np.arange(r.shape[0]) * ts
    deltas = []
    for (i, j), c in scenario.multipliers(model).items():
        if c.varying:
            pair = TransferMatrix([[base[i, j], final[i, j]]]).realize(ts)
            deltas.append((i, j, c.share(t, model.time_unit), pair, np.zeros(pair.n_states)))
    x = np.zeros(before.n_states)
    k = 0

    def measure(du: np.ndarray) -> np.ndarray:
        nonlocal x, k
        x = before.A @ x + before.B @ du
        y = before.C @ x
        for n, (i, j, share, pair, xd) in enumerate(deltas):
            w = share[k - 1] * du[j] if k else 0.0  # u_{k-1} weighted as at its own time
            xd = pair.A @ xd + pair.B @ np.array([w, w])
            deltas[n] = (i, j, share, pair, xd)
            old, new = pair.C_channel[0, 0] @ xd, pair.C_channel[0, 1] @ xd
            y[i] += new - old
        k += 1
        return y

    loop = MPC(model, tuning).external_loop()
    return lambda progress: loop.run_plant(r, measure, v, progress=progress)
