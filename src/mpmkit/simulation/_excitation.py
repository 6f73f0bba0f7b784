"""Set-point profiles, measurement noise and unmeasured output disturbances."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal, get_args

import numpy as np

from mpmkit.errors import ScenarioError, SettingsError
from mpmkit.limits import MAX_SAMPLES
from mpmkit.models import ProcessModel, parse_duration

__all__ = [
    "Disturbance",
    "DisturbanceKind",
    "Excitation",
    "ExcitationKind",
]

ExcitationKind = Literal["step", "dither", "prbs"]

#: For a CV the model's experiment defaults do not name: σ as this share of the CV's range.
DEFAULT_DITHER_SHARE = 0.005
#: ... or this multiple of the CV's measurement-noise σ when larger (the mill case study's
#: dither is 2 × the realistic noise: PSE 0.001 against 0.0005).
DITHER_PER_NOISE = 2.0


@dataclass(frozen=True)
class Excitation:
    """A set-point profile around the operating point.

    Parameters
    ----------
    kind : {"step", "dither", "prbs"}
        ``step``: one set-point steps from its operating point to ``step_to`` at ``step_at``.
        ``dither``: independent white noise of standard deviation ``sigma[cv]`` added to each
        set-point, held one sample. ``prbs``: ± ``sigma[cv]`` with a random sign drawn
        afresh (so switching with probability 1/2) every ``prbs_hold``.
    sigma : dict, optional
        Per-CV amplitude for dither and PRBS, model units; CVs not named get none.
        Default: the model's `ProcessModel.experiment` dither (the mill's: 0.001, 0.001,
        0.1), else 0.5 % of each CV's range.
    step_cv, step_to, step_at :
        The stepped CV and its new set-point in engineering units (default: the model's
        experiment step, the mill's JT to 0.50; else the first CV to its operating point
        plus 10 % of the range) and the step time in the model's time unit.
    prbs_hold : int or str
        The PRBS hold: an int is a number of samples (default 6); a string is a duration,
        ``"30min"``, ``"0.5h"`` (a plain number in the model's time unit), converted with
        the model's sample time and required to be a whole number of samples
        (`hold_samples`).

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> Excitation().sigmas(model)
    {'XD': 0.1, 'XB': 0.05}
    >>> Excitation("prbs", {"XD": 0.2}, prbs_hold="5min").hold_samples(model)
    5
    >>> Excitation.step("XD", 97.0, at=5.0).step_target(model)
    ('XD', 97.0)
    """

    kind: ExcitationKind = "dither"
    sigma: dict[str, float] | None = None
    step_cv: str | None = None
    step_to: float | None = None
    step_at: float = 1.0
    prbs_hold: int | str = 6

    def __post_init__(self) -> None:
        if self.kind not in get_args(ExcitationKind):
            raise ScenarioError(
                f"excitation {self.kind!r} is not one of {', '.join(get_args(ExcitationKind))}"
            )
        for cv, s in (self.sigma or {}).items():
            if not np.isfinite(s) or s < 0:
                raise ScenarioError(f"excitation sigma for {cv}={s!r} must be finite and >= 0")
        hold = self.prbs_hold
        if isinstance(hold, str):
            parse_duration(hold, "s", "prbs_hold")  # checks the form; the unit comes later
        elif isinstance(hold, bool) or not isinstance(hold, int | np.integer):
            raise SettingsError(
                f"prbs_hold={hold!r} must be a whole number of samples or a duration "
                "such as '30min'",
                parameter="prbs_hold",
            )
        elif hold < 1:
            raise ScenarioError(f"prbs_hold={hold} must be >= 1 sample")

    def hold_samples(self, model: ProcessModel) -> int:
        """The PRBS hold in samples of ``model`` (a duration converted by its time unit)."""
        if isinstance(self.prbs_hold, str):
            n = parse_duration(self.prbs_hold, model.time_unit, "prbs_hold") / model.sample_time
        else:
            n = float(self.prbs_hold)
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or not 1 <= round(n) <= MAX_SAMPLES:
            raise SettingsError(
                f"prbs_hold={self.prbs_hold!r} is {n:.6g} samples of {model.sample_time:g} "
                f"{model.time_unit}; it must be a whole number of samples from 1 to "
                f"{MAX_SAMPLES:,} (the longest run)",
                parameter="prbs_hold",
            )
        return round(n)

    @classmethod
    def step(cls, cv: str | None = None, to: float | None = None, at: float = 1.0) -> Excitation:
        return cls(kind="step", sigma={}, step_cv=cv, step_to=to, step_at=at)

    def sigmas(
        self, model: ProcessModel, noise: dict[str, float] | None = None
    ) -> dict[str, float]:
        """The dither / PRBS amplitude of every CV of ``model``, model units.

        Without ``sigma``: the model's experiment dither, else the larger of 0.5 % of the
        CV's range and `DITHER_PER_NOISE` × its measurement-noise σ (``noise``), so the
        default dither is never buried in the noise it is run with."""
        if self.sigma is not None:
            for cv, sigma in self.sigma.items():
                var = model.outputs[model.output_index(cv)]  # names must exist
                if sigma > var.range:
                    raise SettingsError(
                        f"dither σ for {cv}={sigma:g} exceeds the CV's whole range "
                        f"{var.range:g} {var.unit} (limits [{var.low:g}, {var.high:g}])",
                        parameter="dither",
                    )
            return {v.name: float(self.sigma.get(v.name, 0.0)) for v in model.outputs}
        given = model.experiment.dither if model.experiment else {}
        noise = noise or {}
        return {
            v.name: given.get(
                v.name,
                max(DEFAULT_DITHER_SHARE * v.range, DITHER_PER_NOISE * noise.get(v.name, 0.0)),
            )
            for v in model.outputs
        }

    def resolved(self, model: ProcessModel, noise: dict[str, float] | None = None) -> Excitation:
        """This excitation with its amplitudes fixed for ``model`` and ``noise`` (`sigmas`)."""
        if self.kind == "step" or self.sigma is not None:
            return self
        return replace(self, sigma=self.sigmas(model, noise))

    def step_target(self, model: ProcessModel) -> tuple[str, float]:
        """(stepped CV, new set-point in engineering units) for ``model``."""
        exp = model.experiment
        cv = self.step_cv or (exp and exp.step_cv) or model.output_names[0]
        var = model.outputs[model.output_index(cv)]
        if self.step_to is not None:
            to = float(self.step_to)
            # beyond a limit is allowed (the soft limit then holds the CV), beyond a whole
            # range past it is a typo
            if not (math.isfinite(to) and var.low - var.range <= to <= var.high + var.range):
                raise SettingsError(
                    f"step_to={self.step_to!r}: the new set-point of {cv} must lie within one "
                    f"range of its limits [{var.low:g}, {var.high:g}] {var.unit}",
                    parameter="step_to",
                )
            return cv, to
        if exp is not None and exp.step_cv == cv and exp.step_to is not None:
            return cv, float(exp.step_to)
        return cv, min(var.op + 0.1 * var.range, var.high)

    def setpoints(self, model: ProcessModel, n: int, rng: np.random.Generator) -> np.ndarray:
        """Set-points (n, ny) in engineering units."""
        ny = len(model.outputs)
        r = np.tile(model.y_op, (n, 1))
        if self.kind == "step":
            cv, to = self.step_target(model)
            k0 = round(self.step_at / model.sample_time)
            r[k0:, model.output_index(cv)] = to
            return r
        sig = np.array(list(self.sigmas(model).values()))
        if self.kind == "dither":
            return r + rng.standard_normal((n, ny)) * sig
        # prbs: random sign, changed with probability 1/2 at multiples of the hold time
        hold = self.hold_samples(model)
        n_blocks = -(-n // hold)
        signs = rng.choice([-1.0, 1.0], size=(n_blocks, ny))
        return r + signs[np.arange(n) // hold] * sig  # n rows, however long the hold

    def to_dict(self, model: ProcessModel | None = None) -> dict:
        """Settings as recorded in data files (resolved for ``model`` when given)."""
        d: dict = {"kind": self.kind}
        if self.kind == "step":
            cv, to = self.step_target(model) if model else (self.step_cv, self.step_to)
            d.update(cv=cv, to=to, at=self.step_at)
        else:
            d["sigma"] = self.sigmas(model) if model else self.sigma
            if self.kind == "prbs" and model is not None:
                d["hold"] = self.hold_samples(model)  # samples
                d["hold_time"] = d["hold"] * model.sample_time  # model time unit
            elif self.kind == "prbs":
                d["hold"] = self.prbs_hold
        return d


#: Disturbance kinds: deterministic (``step``, ``drift``) and stochastic (``walk``, ``arma``).
DisturbanceKind = Literal["step", "drift", "walk", "arma"]
_STOCHASTIC = ("walk", "arma")
_FORMS = "CV:step@T=SIZE, CV:drift@T=RATE, CV:walk[@T]=STD or CV:arma[@T]=STD,A,C"


@dataclass(frozen=True)
class Disturbance:
    """An unmeasured disturbance added to one CV at the plant output (model units of the CV).

    Kinds, each zero before time ``at`` (model time unit):

    - ``step``: ``size`` from ``at`` on;
    - ``drift``: ``size``·(t − at), ``size`` per time unit;
    - ``walk``: a random walk (integrated white noise, e.g. ore hardness drifting),
      d_k = d_{k−1} + e_k from ``at`` on (d = e at the first sample), with ``size`` the
      standard deviation of the increment e **per sample**. For a standard deviation σ_T
      after a time T, ``size = σ_T·√(Ts/T)`` at sample time Ts;
    - ``arma``: ARMA(1,1) coloured noise d_k = a·d_{k−1} + e_k + c·e_{k−1}, i.e.
      d = (1 + c q⁻¹)/(1 − a q⁻¹) e, with ``size`` the standard deviation of the
      innovation e per sample, pole ``a`` (|a| < 1) and zero ``c``. It starts in its
      stationary state at ``at``; its variance is size²(1 + 2ac + c²)/(1 − a²) and its
      autocorrelation ρ1 = (1 + ac)(a + c)/(1 + 2ac + c²), ρk = a·ρ(k−1).

    The stochastic kinds draw from their own random stream (`simulate` spawns it from the
    run's seed, one per disturbance, and records it), so adding one changes neither the
    dither nor the measurement noise of the same seed.

    Examples
    --------
    >>> d = Disturbance.parse("XD:step@10=0.5")
    >>> d.kind, d.at, d.size, d.stochastic
    ('step', 10.0, 0.5, False)
    >>> d.signal(np.arange(0.0, 16.0, 2.0))
    array([0. , 0. , 0. , 0. , 0. , 0.5, 0.5, 0.5])
    >>> Disturbance.parse("XB:arma=0.01,0.9").to_dict()
    {'cv': 'XB', 'kind': 'arma', 'at': 0.0, 'size': 0.01, 'a': 0.9, 'c': 0.0}
    """

    cv: str
    kind: DisturbanceKind
    at: float = 0.0
    size: float = 0.0
    a: float = 0.0
    c: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in get_args(DisturbanceKind):
            raise ScenarioError(
                f"disturbance kind {self.kind!r} must be one of "
                f"{', '.join(get_args(DisturbanceKind))}"
            )
        for key in ("at", "size", "a", "c"):
            v = getattr(self, key)
            try:
                ok = not isinstance(v, bool) and bool(np.isfinite(float(v)))
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ScenarioError(f"disturbance on {self.cv}: {key}={v!r} must be finite")
            object.__setattr__(self, key, float(v))
        if self.kind in _STOCHASTIC and self.size < 0:
            raise ScenarioError(
                f"disturbance on {self.cv}: {self.kind} std={self.size!r} must be >= 0"
            )
        if self.kind == "arma" and not abs(self.a) < 1:
            raise ScenarioError(
                f"disturbance on {self.cv}: arma pole a={self.a!r} must satisfy |a| < 1"
            )
        if self.kind != "arma" and (self.a != 0 or self.c != 0):
            raise ScenarioError(f"disturbance on {self.cv}: a and c belong to kind 'arma'")

    @classmethod
    def random_walk(cls, cv: str, std: float, at: float = 0.0) -> Disturbance:
        """A random walk on ``cv`` whose increments have standard deviation ``std`` per
        sample, from time ``at`` on."""
        return cls(cv, "walk", at, std)

    @classmethod
    def arma(cls, cv: str, std: float, a: float, c: float = 0.0, at: float = 0.0) -> Disturbance:
        """ARMA(1,1) noise (1 + c q⁻¹)/(1 − a q⁻¹) e on ``cv``, innovation std ``std``."""
        return cls(cv, "arma", at, std, a, c)

    @property
    def stochastic(self) -> bool:
        """Whether the disturbance draws random numbers (``walk``, ``arma``)."""
        return self.kind in _STOCHASTIC

    @classmethod
    def parse(cls, text: str) -> Disturbance:
        """Parse ``CV:step@T=SIZE``, ``CV:drift@T=RATE``, ``CV:walk[@T]=STD`` or
        ``CV:arma[@T]=STD,A,C`` (also ``CV:arma=std=…,a=…,c=…``); T in the model time unit,
        0 when left out (stochastic kinds only)."""
        try:
            cv, rest = text.split(":", 1)
            head, value = rest.split("=", 1)
            kind, sep, at = head.partition("@")
            kind = kind.strip()
            if not sep and kind not in _STOCHASTIC:
                raise ValueError
            when = float(at) if sep else 0.0
            if kind != "arma":
                return cls(cv.strip(), kind, when, float(value))  # type: ignore[arg-type]
            return cls.arma(cv.strip(), *_arma_values(value), at=when)
        except ScenarioError:
            raise  # well formed, but a value is out of range: its own message says which
        except ValueError:
            raise ScenarioError(f"disturbance {text!r} is not of the form {_FORMS}") from None

    def signal(self, t: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """The disturbance at times ``t`` (equally spaced samples); the stochastic kinds
        draw from ``rng``."""
        active = t >= self.at
        if self.kind == "step":
            return np.where(active, self.size, 0.0)
        if self.kind == "drift":
            return np.where(active, self.size * (t - self.at), 0.0)
        if rng is None:
            raise ScenarioError(f"a {self.kind} disturbance needs a random generator")
        n_on = int(np.count_nonzero(active))
        out = np.zeros(t.shape)
        if self.kind == "walk":
            out[active] = np.cumsum(rng.standard_normal(n_on) * self.size)
            return out
        # ARMA(1,1) as d_k = x_k + c x_{k-1}, x_k = a x_{k-1} + e_k, x_{-1} stationary
        e = rng.standard_normal(n_on + 1) * self.size
        x = np.empty(n_on + 1)
        x[0] = e[0] / np.sqrt(1.0 - self.a**2)
        from scipy.signal import lfilter  # a second of start-up: only ARMA disturbances

        x[1:] = lfilter([1.0], [1.0, -self.a], e[1:], zi=[self.a * x[0]])[0]
        out[active] = x[1:] + self.c * x[:-1]
        return out

    def to_dict(self) -> dict:
        d: dict = {"cv": self.cv, "kind": self.kind, "at": self.at, "size": self.size}
        if self.kind == "arma":
            d.update(a=self.a, c=self.c)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Disturbance:
        """Inverse of `to_dict` (other keys, such as the recorded ``stream``, are ignored)."""
        try:
            return cls(**{k: d[k] for k in ("cv", "kind", "at", "size", "a", "c") if k in d})
        except (KeyError, TypeError):
            raise ScenarioError(f"disturbance {d!r}: needs cv, kind, at and size") from None


def _arma_values(text: str) -> tuple[float, float, float]:
    """``STD,A,C`` or ``std=STD,a=A,c=C`` (any order; c defaults to 0)."""
    parts = [p.strip() for p in text.split(",")]
    if all("=" not in p for p in parts):
        if len(parts) not in (2, 3):
            raise ValueError
        std, a, c = (*map(float, parts), 0.0)[:3]
        return std, a, c
    named = {}
    for p in parts:
        key, sep, v = p.partition("=")
        if not sep or key.strip() not in ("std", "a", "c") or key.strip() in named:
            raise ValueError
        named[key.strip()] = float(v)
    if "std" not in named or "a" not in named:
        raise ValueError
    return named["std"], named["a"], named.get("c", 0.0)
