"""An open-loop step test of a model's plant (``mpmkit simulate --open-loop-steps``): the
data `mpmkit.identification.identify` fits a model file to.

Each MV in turn is stepped from its operating point by a share of its range (smaller
where a CV would otherwise run past half its room to a limit), held until its slowest
channel has settled (delay + 4 time constants, 98 %), and stepped back, held as long
again; the others stay at their operating points. The CVs are the plant's exact ZOH
response (the record's convention: y_n is measured before u_n acts), plus white noise.
"""

from __future__ import annotations

import math
from importlib.metadata import version

import numpy as np

from mpmkit.control import channel_timings
from mpmkit.data import Record
from mpmkit.errors import SettingsError
from mpmkit.models import ProcessModel, convert_time
from mpmkit.simulation._closed_loop import check_seed, limit_samples
from mpmkit.simulation._scenario import Scenario, load_scenario

__all__ = ["DEFAULT_STEP_SIZE", "open_loop_steps", "step_hold"]

#: Default step: this share of each MV's range.
DEFAULT_STEP_SIZE = 0.05
#: A step is held until its slowest channel's response is this many time constants old.
SETTLING_TAUS = 4.0
#: The shortest hold, samples (an integrating or very fast column).
MIN_HOLD = 20
#: The longest default hold, samples (a very slow channel: give ``hold``).
MAX_HOLD = 20_000
#: Samples at the operating point before the first step.
LEAD = 10


def step_hold(model: ProcessModel, j: int) -> int:
    """Samples to hold MV ``j``'s step: its column's longest delay + `SETTLING_TAUS` time
    constants of its slowest self-regulating channel (an integrating channel's ramp needs
    only its delay), between `MIN_HOLD` and `MAX_HOLD`.

    Returns
    -------
    int
        The hold, samples.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> [step_hold(wood_berry(), j) for j in range(2)]  # XD/R, XD/S: θ + 4τ + 1
    [69, 88]
    """
    name = model.inputs[j].name
    column = [c for c in channel_timings(model, SETTLING_TAUS, MAX_HOLD) if c.input == name]
    need = max((c.settling for c in column), default=0.0)
    return int(min(max(math.ceil(need), MIN_HOLD), MAX_HOLD))


#: A step is made smaller where it would move a CV past this share of its room to the
#: limit it moves towards (the largest excursion of the plant's response).
CV_ROOM = 0.5


def _step_of(model: ProcessModel, plant: ProcessModel, j: int, size: float, hold: int):
    """MV ``j``'s step: ``size`` of its range, up (down where up passes its high limit),
    made smaller where the plant's response (step and step back) would take a CV past
    `CV_ROOM` of its room to its limits; and the CV that made it smaller (or None)."""
    var = model.inputs[j]
    step = size * var.range
    if var.op + step > var.high:
        step = -step
    if not var.low <= var.op + step <= var.high:
        raise SettingsError(
            f"MV {var.name}: a step of {abs(step):g} {var.unit} from its operating point "
            f"{var.op:g} leaves its limits [{var.low:g}, {var.high:g}] either way; "
            "give a smaller --step-size",
            parameter="step_size",
        )
    t = np.arange(2 * hold + 1) * model.sample_time  # the step and the step back
    scale, bound = 1.0, None
    for i, cv in enumerate(model.outputs):
        e = plant.G[i, j]
        if e is None:
            continue
        pulse = sum(p.step(t) - p.step(t - hold * model.sample_time) for p in e.parts)
        move = step * float(pulse[np.argmax(np.abs(pulse))])  # its largest excursion
        room = (cv.high - cv.op) if move > 0 else (cv.op - cv.low)
        if move != 0 and CV_ROOM * room < abs(move) * scale:
            scale, bound = CV_ROOM * room / abs(move), cv.name
    return step * scale, bound


def _moves(model: ProcessModel, plant: ProcessModel, size: float, holds: list[int]):
    """MV deviations, each MV stepped (`_step_of`) and back in turn, and the steps."""
    n = LEAD + 2 * sum(holds)
    du = np.zeros((n, len(model.inputs)))
    at, steps = LEAD, []
    for j, (var, hold) in enumerate(zip(model.inputs, holds, strict=True)):
        step, bound = _step_of(model, plant, j, size, hold)
        du[at : at + hold, j] = step
        steps.append({"mv": var.name, "size": step, "start_sample": at, "hold_samples": hold,
                      "limited_by": bound})  # fmt: skip
        at += 2 * hold
    return du, steps


def open_loop_steps(
    model: ProcessModel,
    scenario: Scenario | str | None = None,
    step_size: float = DEFAULT_STEP_SIZE,
    hold: int | None = None,
    seed: int = 0,
    noise: dict[str, float] | None = None,
) -> Record:
    """An open-loop step test of the plant ``scenario`` makes of ``model``.

    Parameters
    ----------
    model : ProcessModel
        The model whose variables, limits and sample time the test uses.
    scenario : Scenario or str, optional
        The plant: ``model`` with this scenario's mismatch, from the first sample
        (default: ``none``, the plant equal to the model).
    step_size : float
        Each step's size as a share of its MV's range (default 0.05), up from the
        operating point, or down where up would pass the high limit; smaller where the
        plant's response would take a CV past half its room to the limit it moves
        towards (``meta["steps"][j]["limited_by"]`` names that CV).
    hold : int, optional
        Samples each step is held, and as long again after it (default: `step_hold` per MV).
    seed : int
        Seed of the measurement noise.
    noise : dict, optional
        White measurement-noise σ per CV, model units.

    Returns
    -------
    Record
        One segment: MV after MV stepped and back, no set-points; the steps in
        ``meta["steps"]``.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> rec = open_loop_steps(wood_berry(), noise={"XD": 0.01})
    >>> rec.n_samples, [s["hold_samples"] for s in rec.meta["steps"]]
    (324, [69, 88])
    """
    if not 0 < step_size <= 1:
        raise SettingsError(f"step size {step_size!r}: give a share of the MV range in (0, 1]",
                            parameter="step_size")  # fmt: skip
    if hold is not None and not (isinstance(hold, int) and 1 <= hold <= MAX_HOLD):
        raise SettingsError(f"hold {hold!r}: give 1 to {MAX_HOLD} samples", parameter="hold")
    seed = check_seed(seed)
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario or "none")
    plant = sc.plant(model)
    holds = [hold or step_hold(plant, j) for j in range(len(model.inputs))]
    du, steps = _moves(model, plant, step_size, holds)
    dy = plant.G.channel_outputs(du, model.sample_time).sum(axis=1).T
    sigmas = np.zeros(len(model.outputs))
    for name, s in (noise or {}).items():
        sigmas[model.output_index(name)] = s
    v = np.random.default_rng(seed).standard_normal(dy.shape) * sigmas
    u, y = du + model.u_op, dy + model.y_op
    n = u.shape[0]
    meta = {
        "generator": f"mpmkit {version('mpmkit')} simulate --open-loop-steps",
        "experiment": "open-loop step tests",
        "scenario": sc.to_dict(),
        "seed": seed,
        "noise": dict(noise or {}),
        "step_size": step_size,
        "steps": steps,
        "duration": n * model.sample_time,
        "time_unit": model.time_unit,
        "hours": convert_time(n * model.sample_time, model.time_unit, "h"),
        "sample_time": model.sample_time,
        **limit_samples(model, u, y),
    }
    return Record(np.arange(n) * model.sample_time, u, y + v, None, model, meta)
