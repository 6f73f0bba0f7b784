"""What an excitation will decide, before running it: the Cramér–Rao bound of the time-domain
estimate from the Fisher information of the closed loop it drives.

The information of a row's output-error fit is JᵀJ/σ², with J the sensitivity of the
prediction to the channel parameters on the recorded MVs (`mpmkit.detection.row_information`).
While no constraint is active the closed loop under MPC is linear, so the MVs are the sum of
their responses to each CV's set-point signal and to the measurement noise, and J is the same
sum; for independent signals the cross terms vanish in expectation. So

    M = Σ_c κ_c² M_c + M_v,

with M_c the information of CV c's signal at its basis amplitude, κ_c its scale and M_v that
of the noise-driven MV motion. Noise-free closed-loop runs of each signal (the mean over a
few independent draws: the expectation, not one lucky draw) and one run of the noise give
every M_c and M_v; any amplitude split then costs a few small matrix inverses (no
Monte Carlo). Information grows with the record length, so the bound at T hours is that of
the basis run scaled by its length / T, and the hours a parameter needs follow from it
(`ChannelBound.needed`).

The excitation's cost is measured the same way, on the noise-free runs (the excitation's own
effect): CV standard deviation, and per MV the standard deviation of the moves Δu, the travel
Σ|Δu| per hour and the reversals of Δu per hour; MV and CV limit activity are counted on a
run of the whole excitation with the noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from mpmkit._json import finite as _finite
from mpmkit.control import MPC, MPCTuning
from mpmkit.detection import (
    ChannelBound,
    Tolerances,
    bound_from_information,
    decidable_verdicts,
    row_information,
)
from mpmkit.errors import SettingsError
from mpmkit.limits import MAX_SAMPLES
from mpmkit.models import ProcessModel, convert_time
from mpmkit.simulation import (
    Excitation,
    ExcitationRecipe,
    Scenario,
    SetpointSignal,
    load_scenario,
)

__all__ = ["Basis", "ClosedLoopInformation", "Prediction", "paper_dither", "predict"]


def paper_dither(model: ProcessModel, noise: dict[str, float] | None = None) -> ExcitationRecipe:
    """The paper's excitation as a recipe: white dither held one sample on every CV at the
    model's case-study σ (the mill's 0.001, 0.001, 0.1), else the default
    dither `simulate` runs with that ``noise`` (`Excitation.sigmas`).

    Returns
    -------
    ExcitationRecipe
        One ``white`` `SetpointSignal` per CV, named ``paper dither``.

    Examples
    --------
    >>> from mpmkit.models import mill
    >>> recipe = paper_dither(mill())
    >>> recipe.name, recipe.signals["SLEV"][0].amplitude
    ('paper dither', 0.1)
    """
    sig = Excitation().sigmas(model, noise)
    return ExcitationRecipe(
        {cv: (SetpointSignal("white", s),) for cv, s in sig.items() if s > 0},
        name="paper dither",
        description="white set-point dither held one sample (paper §4)",
    )


@dataclass(frozen=True)
class Basis:
    """The closed loop's response to one signal (or to the noise alone), noise-free.

    ``info``: row → JᵀJ; ``cv_var``, ``move_var``: variances of each CV's excursion and of
    each MV's moves Δu; ``du``: the moves (n, nu), kept to measure travel of mixes exactly.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> cli = ClosedLoopInformation(model, noise={"XD": 0.03, "XB": 0.015}, duration=240.0)
    >>> basis = cli.basis("XD", paper_dither(model).signals["XD"][0])
    >>> basis.label, basis.du.shape
    ('XD:white', (240, 2))
    """

    label: str
    cv: str | None
    signal: SetpointSignal | None
    info: dict[int, np.ndarray]
    cv_var: np.ndarray
    move_var: np.ndarray
    du: np.ndarray
    y: np.ndarray


class ClosedLoopInformation:
    """The closed loop of ``model`` under its MPC around a (hypothesised) ``plant``, for
    runs of ``duration`` (model time unit), and the information of excitations on it.

    Parameters
    ----------
    model : ProcessModel
        The controller's model.
    scenario : Scenario or str
        The plant the prediction is for (``"none"``: the model itself).
    tuning : MPCTuning, optional
        Controller settings (default: the model's case-study tuning).
    noise : dict
        White measurement-noise standard deviation per CV, model units (given, or
        estimated from routine data).
    duration : float
        Length of the basis runs, model time unit; predictions for other lengths scale.
    seed : int
        Seed of the basis realisations.
    tolerances : Tolerances, optional
        Verdict tolerances and confidence levels.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> cli = ClosedLoopInformation(model, noise={"XD": 0.03, "XB": 0.015}, duration=240.0)
    >>> prediction = cli.predict(paper_dither(model), hours=24.0)
    >>> prediction.decidable, prediction.total
    (4, 16)
    """

    #: Independent realisations averaged per signal (`basis`).
    draws: int = 3

    def __init__(
        self,
        model: ProcessModel,
        scenario: Scenario | str = "none",
        tuning: MPCTuning | None = None,
        noise: dict[str, float] | None = None,
        duration: float = 24.0,
        seed: int = 0,
        tolerances: Tolerances | None = None,
    ) -> None:
        self.model = model
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.scenario.check(model)
        self.plant = self.scenario.plant(model)
        if tuning is None:
            case_mpc = model.experiment.mpc if model.experiment else {}
            tuning = MPCTuning.from_dict(case_mpc, where=f"model {model.name}: tuning")
        self.tuning = tuning
        self.noise = {k: float(v) for k, v in (noise or {}).items()}
        for cv, s in self.noise.items():
            model.output_index(cv)
            if not (math.isfinite(s) and s >= 0):
                raise SettingsError(
                    f"noise for {cv}={s!r} must be finite and >= 0", parameter="noise"
                )
        if not any(s > 0 for s in self.noise.values()):
            raise SettingsError(
                "a prediction needs the measurement-noise level of at least one CV "
                "(--noise CV=STD): without noise every parameter is known exactly",
                parameter="noise",
            )
        n = duration / model.sample_time
        if not (math.isfinite(n) and 100 <= round(n) <= MAX_SAMPLES):
            raise SettingsError(
                f"duration {duration:g} {model.time_unit} is {n:.4g} samples of "
                f"{model.sample_time:g} {model.time_unit}; from 100 to {MAX_SAMPLES:,}",
                parameter="hours",
            )
        self.n = round(n)
        self.duration = self.n * model.sample_time
        self.seed = seed
        self.tol = tolerances or Tolerances()
        self.loop = MPC(model, tuning).closed_loop(self.plant.G.realize(model.sample_time))
        self._cache: dict[tuple, Basis] = {}
        self.truth = self.scenario.visible_truth(model)
        v = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[2]).standard_normal(
            (self.n, len(model.outputs))
        ) * np.array([self.noise.get(c, 0.0) for c in model.output_names])
        self.noise_basis = self._run("noise", None, None, np.zeros_like(v), v)

    @property
    def hours(self) -> float:
        return convert_time(self.duration, self.model.time_unit, "h")

    def _run(self, label, cv, signal, r, v) -> Basis:
        res = self.loop.run(r, v)
        u = np.cumsum(res.du, axis=0)
        info = row_information(self.model, self.plant, u, self.duration, self.tol)
        return Basis(label, cv, signal, info, res.y.var(axis=0), res.du.var(axis=0), res.du, res.y)

    def basis(self, cv: str, signal: SetpointSignal, stream: int = 0) -> Basis:
        """The noise-free response to ``signal`` on ``cv``'s set-point (cached); ``stream``
        tells apart the random draws of independent components.

        The information and costs are the mean over `draws` independent realisations (the
        moves and responses are the first's, for the travel of a mix): one draw of a PRBS
        with long holds varies by several per cent in information, and a design searched
        on single draws picks the lucky ones.
        """
        key = (cv, signal, stream)
        hit = self._cache.get(key)
        if hit is None:
            runs = [self._draw(cv, signal, stream + 1000 * k) for k in range(self.draws)]
            hit = replace(
                runs[0],
                info={i: sum(r.info[i] for r in runs) / len(runs) for i in runs[0].info},
                cv_var=sum(r.cv_var for r in runs) / len(runs),
                move_var=sum(r.move_var for r in runs) / len(runs),
            )
            self._cache[key] = hit
        return hit

    def _draw(self, cv: str, signal: SetpointSignal, stream: int) -> Basis:
        i = self.model.output_index(cv)
        seq = np.random.SeedSequence(self.seed, spawn_key=(7, i, stream))
        r = np.zeros((self.n, len(self.model.outputs)))
        r[:, i] = signal.realise(self.model, self.n, np.random.default_rng(seq))
        return self._run(f"{cv}:{signal.family}", cv, signal, r, np.zeros_like(r))

    def bases(self, recipe: ExcitationRecipe) -> list[Basis]:
        """One basis per component of ``recipe`` (at its amplitude)."""
        return [self.basis(cv, s, k) for cv, k, s in recipe.components() if s.amplitude > 0]

    def information(self, parts: list[tuple[Basis, float]]) -> dict[int, np.ndarray]:
        """M = Σ κ² M_b + M_v for (basis, κ) pairs, at the basis length."""
        out = {i: m.copy() for i, m in self.noise_basis.info.items()}
        for b, k in parts:
            for i, m in b.info.items():
                out[i] = out[i] + k * k * m
        return out

    def bounds(
        self, info: dict[int, np.ndarray], hours: float | None = None
    ) -> list[ChannelBound]:
        """The bound after ``hours`` (default: the basis length) for information ``info``."""
        scale = 1.0 if hours is None else hours / self.hours
        scaled = {i: m * scale for i, m in info.items()}
        duration = self.duration * scale
        return bound_from_information(
            self.model, self.plant, scaled, self.noise, duration, self.tol
        )

    def predict(self, recipe: ExcitationRecipe, hours: float | None = None) -> Prediction:
        """What ``recipe`` will decide after ``hours`` (default: the basis length)."""
        recipe.check(self.model)
        parts = [(b, 1.0) for b in self.bases(recipe)]
        return self._prediction(recipe, parts, hours)

    def _prediction(self, recipe, parts, hours) -> Prediction:
        hours = self.hours if hours is None else float(hours)
        b = self.bounds(self.information(parts), hours)
        needed = {}
        for cb in b:
            t = self.truth[(cb.output, cb.input)]
            for p, h in cb.needed(hours).items():
                needed[(cb.output, cb.input, p)] = 0.0 if t[p] is None else h
        du = sum((k * bb.du for bb, k in parts), np.zeros_like(self.noise_basis.du))
        y = sum((k * bb.y for bb, k in parts), np.zeros_like(self.noise_basis.y))
        cost = ExcitationCost.of(self.model, du, y)
        # the standard deviations as expected over draws (independent parts: variances add);
        # travel and reversals are those of the first draw's mix
        cv_var = sum((k * k * bb.cv_var for bb, k in parts), np.zeros(len(self.model.outputs)))
        mv_var = sum((k * k * bb.move_var for bb, k in parts), np.zeros(len(self.model.inputs)))
        cost = replace(
            cost,
            cv_std={v.name: float(np.sqrt(cv_var[i])) for i, v in enumerate(self.model.outputs)},
            move_std={v.name: float(np.sqrt(mv_var[j])) for j, v in enumerate(self.model.inputs)},
        )
        return Prediction(
            excitation=recipe,
            hours=hours,
            bounds=b,
            decidable=decidable_verdicts(b, self.truth),
            total=4 * len(b),
            needed=needed,
            cost=cost,
            truth=self.truth,
            tolerances=self.tol,
        )


@dataclass(frozen=True)
class ExcitationCost:
    """What an excitation costs the plant, from its noise-free closed-loop run.

    ``cv_std``: CV excursion standard deviation (CV units); ``move_std``: standard deviation
    of the moves Δu; ``travel``: Σ|Δu| per hour; ``reversals``: sign changes of Δu per hour
    (moves below 1e-6 of the MV's range ignored). Keys: variable names. In a `Prediction`
    the two standard deviations are the expectation over the draws of
    `ClosedLoopInformation.basis`; travel and reversals are those of one draw.

    Examples
    --------
    >>> cost = ExcitationCost(
    ...     cv_std={"XD": 0.036}, move_std={"R": 0.026}, travel={"R": 1.26}, reversals={"R": 35.3}
    ... )
    >>> cost.travel["R"]
    1.26
    """

    cv_std: dict[str, float]
    move_std: dict[str, float]
    travel: dict[str, float]
    reversals: dict[str, float]

    @classmethod
    def of(cls, model: ProcessModel, du: np.ndarray, y: np.ndarray) -> ExcitationCost:
        hours = convert_time(len(du) * model.sample_time, model.time_unit, "h")
        rev = {}
        for j, v in enumerate(model.inputs):
            d = du[:, j]
            s = np.sign(np.where(np.abs(d) > 1e-6 * v.range, d, 0.0))
            s = s[s != 0]
            rev[v.name] = float(np.count_nonzero(np.diff(s))) / hours
        return cls(
            cv_std={v.name: float(y[:, i].std()) for i, v in enumerate(model.outputs)},
            move_std={v.name: float(du[:, j].std()) for j, v in enumerate(model.inputs)},
            travel={
                v.name: float(np.abs(du[:, j]).sum()) / hours for j, v in enumerate(model.inputs)
            },
            reversals=rev,
        )

    def ratio(self, other: ExcitationCost) -> dict[str, dict[str, float]]:
        """Each figure over ``other``'s (the paper dither's)."""
        out = {}
        for key in ("cv_std", "move_std", "travel", "reversals"):
            a, b = getattr(self, key), getattr(other, key)
            out[key] = {k: (a[k] / b[k] if b[k] > 0 else math.inf) for k in a}
        return out


@dataclass(frozen=True)
class Prediction:
    """The predicted bound of one excitation after ``hours``.

    ``decidable`` of ``total`` verdicts (`decidable_verdicts`); ``needed``: hours each
    parameter (output, input, part) needs to be decided (0 when no record can see it,
    inf when unidentifiable or on a tolerance edge); ``cost``: `ExcitationCost`.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> cli = ClosedLoopInformation(model, noise={"XD": 0.03, "XB": 0.015}, duration=240.0)
    >>> prediction = cli.predict(paper_dither(model), hours=24.0)
    >>> prediction.hours, sorted(prediction.cost.cv_std)
    (24.0, ['XB', 'XD'])
    """

    excitation: ExcitationRecipe
    hours: float
    bounds: list[ChannelBound]
    decidable: int
    total: int
    needed: dict[tuple[str, str, str], float]
    cost: ExcitationCost
    truth: dict
    tolerances: Tolerances
    notes: list[str] = field(default_factory=list)

    def hours_to_share(self, share: float = 0.9) -> float:
        """Hours until ``share`` of the verdicts are decidable (parameter verdicts; a
        channel's mismatch word follows its parameters)."""
        n_target = math.ceil(share * self.total)
        # mismatch words: decided when any true direction, or all parameters of a matched
        # channel, are; evaluate the count on a grid of lengths
        grid = sorted({h for h in self.needed.values() if math.isfinite(h)} | {0.0})
        for h in grid:
            if self._count_at(h) >= n_target:
                return h
        return math.inf

    def _count_at(self, hours: float) -> int:
        n = 0
        parts = ("gain", "dynamics", "delay")
        for b in self.bounds:
            t = self.truth[(b.output, b.input)]
            ok = {p: self.needed[(b.output, b.input, p)] <= hours for p in parts}
            n += sum(ok.values())
            directional = [p for p in parts if t[p] not in (None, "none")]
            n += any(ok[p] for p in directional) if directional else all(ok.values())
        return n

    def half_widths(self, hours: float | None = None) -> dict[tuple[str, str, str], float]:
        """Predicted 95 % (``confidence`` level) half-widths after ``hours``."""
        scale = 1.0 if hours is None else math.sqrt(self.hours / hours)
        z = self.tolerances.z
        out = {}
        for b in self.bounds:
            for p, sd in (("gain", b.gain_sd), ("dynamics", b.dynamics_sd), ("delay", b.delay_sd)):
                out[(b.output, b.input, p)] = z * sd * scale
        return out

    def to_dict(self) -> dict:
        return {
            "excitation": self.excitation.to_dict(),
            "hours": self.hours,
            "decidable": self.decidable,
            "total": self.total,
            "hours_to_90_percent": _finite(self.hours_to_share(0.9)),
            "channels": [b.to_dict() for b in self.bounds],
            "hours_needed": {"/".join(k): _finite(v) for k, v in self.needed.items()},
            "cost": self.cost.__dict__,
            "notes": self.notes,
        }


def predict(
    model: ProcessModel,
    excitation: ExcitationRecipe,
    hours: float,
    noise: dict[str, float],
    scenario: Scenario | str = "none",
    tuning: MPCTuning | None = None,
    seed: int = 0,
    tolerances: Tolerances | None = None,
) -> Prediction:
    """The predicted Cramér–Rao bound and verdicts of ``excitation`` after ``hours``.

    See `ClosedLoopInformation`; ``scenario`` is the plant the prediction is for (its
    mismatch sets which verdicts are directions), ``"none"`` for a matched model.

    Returns
    -------
    Prediction
        The bound of every channel parameter, how many verdicts are decidable, the hours
        each needs and the excitation's cost.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> p = predict(model, paper_dither(model), 24.0, {"XD": 0.03, "XB": 0.015})  # doctest: +SKIP
    >>> p.decidable, p.total  # doctest: +SKIP
    (4, 16)
    """
    duration = convert_time(hours, "h", model.time_unit)
    cli = ClosedLoopInformation(model, scenario, tuning, noise, duration, seed, tolerances)
    return cli.predict(excitation)
