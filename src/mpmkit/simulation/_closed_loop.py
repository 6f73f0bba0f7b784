"""Closed-loop simulation: plant (model with mismatch) under the model's constrained MPC.

One control step k, all in deviation variables (paper Fig. 2):

1. measure y_k = C_p x_k + v_k (v: measurement noise plus unmeasured disturbances);
2. internal-model correction d̂_k = y_k − C x̂_k;
3. solve the QP for ΔU with set-point r_k held over the horizon; u_k = u_{k−1} + Δu_k;
4. advance the plant and the controller's model with the same u_k.

The step itself is the controller's (`MPC.closed_loop`, fused into one product per step);
this module only wires model, plant, controller, excitation and recording.

The record keeps what a historian would: time, u_k, y_k and r_k in engineering units.
"""

from __future__ import annotations

import sys
import time as _time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from importlib.metadata import version

import numpy as np
from tqdm import tqdm

from mpmkit.control import MPC, MPCTuning
from mpmkit.data import DataWarning, Record
from mpmkit.errors import SettingsError
from mpmkit.limits import MAX_SAMPLES, MAX_SEED
from mpmkit.models import ProcessModel, convert_time, parse_duration
from mpmkit.plants import load_physical
from mpmkit.simulation._build import excitation_from_text
from mpmkit.simulation._excitation import Disturbance, Excitation
from mpmkit.simulation._plant_loop import plant_model, plant_run, varying_run
from mpmkit.simulation._scenario import Scenario, load_scenario
from mpmkit.simulation._signals import ExcitationRecipe, ExcitationSchedule

__all__ = [
    "DEFAULT_SAMPLES",
    "RunOptions",
    "check_seed",
    "default_scenario",
    "disturbance_streams",
    "limit_notes",
    "limit_samples",
    "run_length",
    "simulate",
]

#: Default run length per excitation, in samples (any model; the mill case study's 60 h of
#: dither or PRBS and 10 h around the step at its 10 s sample time).
DEFAULT_SAMPLES = {"dither": 21600, "step": 3600, "prbs": 21600}

_PROGRESS_CHUNK = 2000
#: A variable within this share of its range of a limit is at the limit.
_AT_LIMIT = 1e-6

#: Spawn key of the run's stream that the stochastic disturbances' streams descend from
#: (0: set-points, 1: measurement noise).
_DISTURBANCE_STREAM = 2


def run_length(
    model: ProcessModel,
    kind: str,
    duration: float | str | None = None,
    hours: float | None = None,
) -> tuple[float, int]:
    """(duration in the model's time unit, samples) of a run.

    ``duration``: a number in the model's time unit or a string with a unit (``"24h"``,
    ``"1440min"``, ``"2d"``); ``hours``: the same in hours. Neither: `DEFAULT_SAMPLES` of
    the excitation ``kind``.
    """
    if duration is not None and hours is not None:
        raise SettingsError("give duration or hours, not both", parameter="duration")
    if hours is not None:
        duration = convert_time(parse_duration(hours, "h", "hours"), "h", model.time_unit)
        name = "hours"
    elif duration is not None:
        duration = parse_duration(duration, model.time_unit)
        name = "duration"
    else:
        samples = DEFAULT_SAMPLES.get(kind, DEFAULT_SAMPLES["dither"])
        duration, name = samples * model.sample_time, "duration"
    n = round(duration / model.sample_time)
    if n < 2:
        raise SettingsError(
            f"{name}: a run of {duration:g} {model.time_unit} gives {n} samples; need at least 2",
            parameter=name,
        )
    if n > MAX_SAMPLES:
        raise SettingsError(
            f"{name}: a run of {duration:g} {model.time_unit} gives {n:,} samples of "
            f"{model.sample_time:g} {model.time_unit}; at most {MAX_SAMPLES:,} are supported",
            parameter=name,
        )
    return float(duration), n


def limit_samples(model: ProcessModel, u: np.ndarray, y: np.ndarray) -> dict:
    """Samples at which each CV's noise-free value is at or beyond a limit
    (``cv_at_limits``) and each MV sits at a limit (``mv_at_limits``), non-zero only;
    "at" is within 1e-6 of the variable's range.

    The QP's own soft-limit flag (``soft_limit_steps``) counts predicted violations; these
    count what happened, so a dither that pushes a CV onto its limit is never silent."""
    out: dict[str, dict[str, int]] = {"cv_at_limits": {}, "mv_at_limits": {}}
    pairs = (("cv_at_limits", y, model.outputs), ("mv_at_limits", u, model.inputs))
    for key, arr, vars_ in pairs:
        for j, v in enumerate(vars_):
            slack = _AT_LIMIT * v.range
            hits = (arr[:, j] >= v.high - slack) | (arr[:, j] <= v.low + slack)
            if hits.any():
                out[key][v.name] = int(hits.sum())
    return out


def limit_notes(record: Record) -> list[str]:
    """The warnings `limit_samples` implies for a simulated record, one line each.

    Returns
    -------
    list of str
        One note per CV or MV the record's ``cv_at_limits`` / ``mv_at_limits`` metadata
        names; empty when none sat at a limit.

    Examples
    --------
    >>> from mpmkit.data import Record
    >>> from mpmkit.models import wood_berry
    >>> m, n = wood_berry(), 4
    >>> rec = Record(np.arange(n) * m.sample_time, np.tile(m.u_op, (n, 1)),
    ...              np.tile(m.y_op, (n, 1)), None, m, meta={"cv_at_limits": {"XD": 3}})
    >>> print(limit_notes(rec)[0])  # doctest: +ELLIPSIS
    CV XD was at or beyond its limits [90, 99.5] mol % at 3 of 4 samples: ...
    """
    meta, model, n = record.meta, record.model, record.n_samples
    notes = []
    variables = {v.name: v for v in (*model.inputs, *model.outputs)}
    for kind, key in (("CV", "cv_at_limits"), ("MV", "mv_at_limits")):
        for name, k in meta.get(key, {}).items():
            v = variables[name]
            notes.append(
                f"{kind} {name} was at or beyond its limits [{v.low:g}, {v.high:g}] {v.unit} "
                f"at {k} of {n} samples: the loop is not linear there, and the diagnosis "
                "assumes it is; a smaller dither or wider limits keep it inside"
            )
    return notes


def check_seed(seed: object, name: str = "seed") -> int:
    """``seed`` as an int in [0, `MAX_SEED`], or `SettingsError` naming ``name``.

    Returns
    -------
    int
        ``seed`` as a plain Python int.

    Examples
    --------
    >>> check_seed(np.int64(7))
    7
    >>> check_seed(-1, "base_seed")
    Traceback (most recent call last):
    ...
    mpmkit.errors.SettingsError: base_seed=-1 must be a whole number from 0 to 9223372036854775807
    """
    if (
        isinstance(seed, bool)
        or not isinstance(seed, int | np.integer)
        or not (0 <= seed <= MAX_SEED)
    ):
        raise SettingsError(
            f"{name}={seed!r} must be a whole number from 0 to {MAX_SEED}", parameter=name
        )
    return int(seed)


def default_scenario(model: ProcessModel) -> str:
    """The scenario of a run of ``model`` that names none: its case study's
    (`ExperimentDefaults.scenario`), else ``none`` (plant = model); `mpmkit.cases` also
    offers a case's scenario for a model with its channels (`cases.default_scenario`).

    Returns
    -------
    str
        A scenario name.

    Examples
    --------
    >>> from mpmkit.models import Element, ProcessModel, TransferMatrix, Variable
    >>> m = ProcessModel("m", (Variable("U", "", 0.0, -1.0, 1.0),),
    ...                  (Variable("Y", "", 0.0, -1.0, 1.0),),
    ...                  TransferMatrix([[Element(1.0, 1.0)]]), "h", 0.1)
    >>> default_scenario(m)
    'none'
    """
    exp = model.experiment
    return exp.scenario if exp is not None and exp.scenario else "none"


def _run_meta(model, res, u: np.ndarray, moved: np.ndarray, wall: float) -> dict:
    """What the run did: soft-limit steps, limit samples (of the CVs as the disturbances
    ``moved`` them, without the measurement noise), wall time."""
    return {
        "soft_limit_steps": res.soft_steps,
        **limit_samples(model, u, res.y + moved + model.y_op),
        "wall_seconds": round(wall, 3),
    }


def _loop(model, tuning, scenario, physical, r, v, progress: bool):
    """(result, wall seconds) of the closed loop: the model with the scenario's mismatch
    (changing during the run when it starts late or ramps), or a physical plant."""
    n = len(r)
    if physical is not None:
        return _run(plant_run(model, tuning, physical, r, v), n, progress)
    if scenario.varying:
        return _run(varying_run(model, tuning, scenario, r, v), n, progress)
    loop = MPC(model, tuning).closed_loop(scenario.plant(model).G.realize(model.sample_time))
    return _run(lambda cb: loop.run(r, v, progress=cb), n, progress)


def _late_changes(model: ProcessModel, scenario: Scenario, duration: float) -> None:
    """Warn of a scenario change that starts after the run ends: the run never sees it."""
    for c in scenario.channels:
        start = c.time_in("start", model.time_unit)
        if start >= duration:
            warnings.warn(
                f"scenario {scenario.name}: the change of {c.output}/{c.input} starts at "
                f"{start:g} {model.time_unit}, after the run's {duration:g} "
                f"{model.time_unit}: the run never sees it",
                DataWarning,
                stacklevel=3,
            )


def _noise_and_disturbances(
    model: ProcessModel,
    n: int,
    rng: np.random.Generator,
    noise: dict[str, float],
    disturbances: Sequence[Disturbance],
    streams: Sequence[np.random.SeedSequence | None],
) -> tuple[np.ndarray, np.ndarray]:
    """Measurement noise plus unmeasured output disturbances v (n, ny), model units, and
    the disturbances alone (what moves the CV itself, not its measurement)."""
    for cv, s in noise.items():
        if cv not in model.output_names:
            raise SettingsError(
                f"noise for {cv!r}: not a CV of model {model.name} "
                f"({', '.join(model.output_names)})",
                parameter="noise",
            )
        var = model.outputs[model.output_index(cv)]
        if not (np.isfinite(s) and 0 <= s <= 10 * var.range):
            raise SettingsError(
                f"noise for {cv}={s!r} must be finite, >= 0 and at most 10 × the CV's range "
                f"({10 * var.range:g} {var.unit})",
                parameter="noise",
            )
    for d in disturbances:
        model.output_index(d.cv)
    v = rng.standard_normal((n, len(model.outputs))) * np.array(
        [noise.get(c, 0.0) for c in model.output_names]
    )
    t = np.arange(n) * model.sample_time
    moved = np.zeros_like(v)
    for d, stream in zip(disturbances, streams, strict=True):
        gen = None if stream is None else np.random.default_rng(stream)
        signal = d.signal(t, gen)
        _check_disturbance(model, d, signal, t)
        moved[:, model.output_index(d.cv)] += signal
    return v + moved, moved


def _check_disturbance(model, d: Disturbance, signal: np.ndarray, t: np.ndarray) -> None:
    """A disturbance that moves its CV by more than 10 × the CV's range (as noise may)
    within the run is refused, naming it, before the controller's QP meets it."""
    var = model.outputs[model.output_index(d.cv)]
    k = int(np.argmax(np.abs(signal))) if signal.size else 0
    peak = float(abs(signal[k])) if signal.size else 0.0
    if not np.isfinite(peak) or peak > 10 * var.range:
        drawn = (
            " in this draw (the run's seed and length set it; a smaller σ or a shorter run "
            "stays within)"
            if d.kind in ("walk", "arma")
            else ""
        )
        raise SettingsError(
            f"disturbance {d.cv}:{d.kind}@{d.at:g}: it reaches {peak:.3g} {var.unit} at "
            f"{t[k]:g} {model.time_unit}{drawn}; {d.cv}'s range is {var.range:g} {var.unit} "
            f"and a disturbance may reach 10 × that ({10 * var.range:g} {var.unit})",
            parameter="disturbance",
        )


def disturbance_streams(
    seed: int, disturbances: Sequence[Disturbance]
) -> list[np.random.SeedSequence | None]:
    """The random stream of each stochastic disturbance of a run with ``seed`` (None for
    the deterministic ones): child ``i`` of the run's third stream, ``i`` the disturbance's
    position in the list. The first two streams (set-points, measurement noise) do not
    depend on the disturbances.

    Returns
    -------
    list of numpy.random.SeedSequence or None
        One entry per disturbance, in order.

    Examples
    --------
    >>> streams = disturbance_streams(
    ...     42, [Disturbance("XD", "step", 5.0, 0.1), Disturbance.random_walk("XB", 0.01)]
    ... )
    >>> streams[0] is None, streams[1].spawn_key
    (True, (2, 1))
    """
    return [
        np.random.SeedSequence(seed, spawn_key=(_DISTURBANCE_STREAM, i)) if d.stochastic else None
        for i, d in enumerate(disturbances)
    ]


def _settings_meta(
    model: ProcessModel,
    scenario: Scenario,
    excitation: Excitation,
    duration: float,
    seed: int,
    noise: dict[str, float],
    disturbances: Sequence[Disturbance],
) -> dict:
    """How a run was made, as its record's metadata (durations in the model's time unit,
    ``hours`` the same in hours)."""
    return {
        "generator": f"mpmkit {version('mpmkit')} simulate",
        "scenario": scenario.to_dict(),
        "excitation": excitation.to_dict(model),
        "seed": seed,
        "duration": duration,
        "time_unit": model.time_unit,
        "hours": convert_time(duration, model.time_unit, "h"),
        "sample_time": model.sample_time,
        "noise": noise,
        "disturbances": [
            d.to_dict() if s is None else {**d.to_dict(), "stream": _stream_dict(s)}
            for d, s in zip(disturbances, disturbance_streams(seed, disturbances), strict=True)
        ],
    }


def _stream_dict(s: np.random.SeedSequence) -> dict:
    """A stream as ``np.random.SeedSequence(entropy, spawn_key=spawn_key)`` rebuilds it."""
    return {"entropy": int(s.entropy), "spawn_key": list(s.spawn_key)}


def _resolve(model, scenario, excitation, tuning):
    """The defaults of `simulate`: the model's case-study scenario and tuning."""
    if scenario is None:
        scenario = default_scenario(model)
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    if isinstance(excitation, str):
        excitation = excitation_from_text(excitation, model)
    elif isinstance(excitation, ExcitationRecipe | ExcitationSchedule):
        excitation.check(model)
    if tuning is None:
        case_mpc = model.experiment.mpc if model.experiment else {}
        tuning = MPCTuning.from_dict(case_mpc, where=f"model {model.name}: tuning")
    return model, scenario, excitation, tuning


def _plant_side(model, scenario, plant: str | None):
    """(model, scenario, physical scenario) of a run: with a ``plant`` the model checked
    against it and a physical scenario (the model scenario is then ``none``)."""
    if plant is None:
        return model, scenario, None
    model = plant_model(plant, model)
    return model, "none", load_physical("none" if scenario is None else scenario)


def _run(run, n: int, progress: bool):
    """(``run(callback)``'s loop result, wall seconds), with a progress bar when asked."""
    bar = tqdm(
        total=n, unit="step", desc="simulate", disable=not progress, file=sys.stderr, leave=False
    )
    wall = _time.perf_counter()
    res = run((lambda k: bar.update(k - bar.n)) if progress else None)
    wall = _time.perf_counter() - wall
    bar.update(n - bar.n)
    bar.close()
    return res, wall


@dataclass(frozen=True)
class RunOptions:
    """The options of a run beyond its model, scenario, excitation, length, seed and noise
    (`simulate`'s keywords).

    Parameters
    ----------
    disturbances : sequence of Disturbance
        Unmeasured output disturbances: steps, drifts, random walks, ARMA(1,1) noise.
    tuning : MPCTuning, optional
        Controller settings (default: the model's case-study tuning,
        `ExperimentDefaults.mpc`, e.g. the Wood–Berry column's; else `MPCTuning()`).
    progress : bool
        Show a progress bar on standard error.
    hours : float, optional
        Run length in hours (converted to the model's time unit), instead of ``duration``.
    plant : str, optional
        A plant other than the model with a mismatch (`mpmkit.plants.PHYSICAL_PLANTS`:
        ``"nonlinear-mill"``, the 2013 grinding circuit). ``scenario`` is then a physical
        scenario (`mpmkit.plants.load_physical`: ``none``, ``harder-ore``, ``liner-wear``,
        ``coarser-feed``, ``hardness-drift`` or a TOML file; default ``none``).

    Examples
    --------
    >>> RunOptions(hours=2.0).progress
    False
    """

    disturbances: Sequence[Disturbance] = ()
    tuning: MPCTuning | None = None
    progress: bool = False
    hours: float | None = None
    plant: str | None = None


def simulate(
    model: ProcessModel,
    scenario: Scenario | str | None = None,
    excitation: Excitation | str = "dither",
    duration: float | str | None = None,
    seed: int = 0,
    noise: dict[str, float] | None = None,
    **options,
) -> Record:
    """Simulate the plant under MPC and return what a historian would record.

    Parameters
    ----------
    model : ProcessModel
        The controller's model (`mpmkit.cases` has the case studies': ``mpmkit.simulate``
        runs the grinding mill, paper eq. 2, when given none).
    scenario : Scenario or str, optional
        Plant = model with this mismatch (a scenario or a TOML path). Default: the
        model's case-study scenario (the mill's ``paper``), else ``none``
        (`default_scenario`).
    excitation : Excitation, ExcitationRecipe, ExcitationSchedule or str
        Set-point profile: ``"dither"``, ``"step"``, ``"prbs"``, or an excitation file (a
        ``.toml`` recipe or a ``.csv`` offset schedule, `load_excitation`). A schedule's
        length is the default run length.
    duration : float or str, optional
        Run length in the model's time unit, or with a unit: ``"24h"``, ``"1440min"``,
        ``"2d"`` (default `DEFAULT_SAMPLES` of the excitation).
    seed : int
        Seed of every random stream: set-points (dither, PRBS), measurement noise and, one
        each, the stochastic disturbances (`disturbance_streams`, recorded in the metadata).
    noise : dict, optional
        Measurement-noise standard deviation per CV, model units.
    **options
        `RunOptions`' fields: ``disturbances``, ``tuning``, ``progress``, ``hours``,
        ``plant``.

    Returns
    -------
    Record
        Time, MVs, CVs and set-points in engineering units, and how the run was made.

    Examples
    --------
    >>> from mpmkit.models import Element, ProcessModel, TransferMatrix, Variable
    >>> m = ProcessModel("m", (Variable("U", "", 0.0, -10.0, 10.0),),
    ...                  (Variable("Y", "", 0.0, -10.0, 10.0),),
    ...                  TransferMatrix([[Element(1.0, 1.0)]]), "h", 0.1)
    >>> simulate(m, duration=2.0, seed=1).n_samples
    20
    """
    return _simulate(model, scenario, excitation, duration, seed, noise, RunOptions(**options))


def _simulate(model, scenario, excitation, duration, seed, noise, opt: RunOptions) -> Record:
    """`simulate` with its options as a `RunOptions`."""
    plant, hours = opt.plant, opt.hours
    model, scenario, physical = _plant_side(model, scenario, plant)
    model, scenario, excitation, tuning = _resolve(model, scenario, excitation, opt.tuning)
    if isinstance(excitation, ExcitationSchedule) and duration is None and hours is None:
        duration = len(excitation) * model.sample_time  # the whole schedule
    duration, n = run_length(model, excitation.kind, duration, hours)
    _late_changes(model, scenario, duration)
    seed = check_seed(seed)
    noise = dict(noise or {})
    if isinstance(excitation, Excitation):
        excitation = excitation.resolved(model, noise)  # default dither above the noise
    rng_sp, rng_noise = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    r = excitation.setpoints(model, n, rng_sp) - model.y_op
    streams = disturbance_streams(seed, opt.disturbances)
    v, moved = _noise_and_disturbances(model, n, rng_noise, noise, opt.disturbances, streams)
    res, wall = _loop(model, tuning, scenario, physical if plant else None, r, v, opt.progress)
    u = np.cumsum(res.du, axis=0) + model.u_op
    meta = {
        **_settings_meta(model, scenario, excitation, duration, seed, noise, opt.disturbances),
        **({} if plant is None else {"plant": plant, "physical": physical.to_dict()}),
        **_run_meta(model, res, u, moved, wall),
    }
    return Record(
        time=np.arange(n) * model.sample_time,
        u=u,
        y=res.y + v + model.y_op,
        r=r + model.y_op,
        model=model,
        meta=meta,
        tuning=tuning,
        tuning_source="record",
    )
