"""Set-point profiles, measurement noise and unmeasured output disturbances (SPEC §4)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from mpmkit.errors import ScenarioError
from mpmkit.models import MILL_DITHER, ProcessModel

__all__ = ["DEFAULT_DITHER", "Disturbance", "Excitation", "ExcitationKind"]

ExcitationKind = Literal["step", "dither", "prbs"]

#: The mill's dither σ per CV (kept here under its old name; it lives in the mill case study,
#: `mpmkit.models.MILL_DITHER`, and reaches runs through `ProcessModel.experiment`).
DEFAULT_DITHER = MILL_DITHER

#: For a CV the model's experiment defaults do not name: σ as this share of the CV's range.
DEFAULT_DITHER_SHARE = 0.005


@dataclass(frozen=True)
class Excitation:
    """A set-point profile around the operating point.

    Parameters
    ----------
    kind : {"step", "dither", "prbs"}
        ``step``: one set-point steps from its operating point to ``step_to`` at ``step_at``.
        ``dither``: independent white noise of standard deviation ``sigma[cv]`` added to each
        set-point, held one sample. ``prbs``: ± ``sigma[cv]`` switching at random, held at
        least ``prbs_hold`` samples.
    sigma : dict, optional
        Per-CV amplitude for dither and PRBS, model units; CVs not named get none.
        Default: the model's `ProcessModel.experiment` dither (the mill's: 0.001, 0.001,
        0.1), else 0.5 % of each CV's range.
    step_cv, step_to, step_at :
        The stepped CV and its new set-point in engineering units (default: the model's
        experiment step, the mill's JT to 0.50; else the first CV to its operating point
        plus 10 % of the range) and the step time in the model's time unit.
    """

    kind: ExcitationKind = "dither"
    sigma: dict[str, float] | None = None
    step_cv: str | None = None
    step_to: float | None = None
    step_at: float = 1.0
    prbs_hold: int = 6

    def __post_init__(self) -> None:
        if self.kind not in get_args(ExcitationKind):
            raise ScenarioError(
                f"excitation {self.kind!r} is not one of {', '.join(get_args(ExcitationKind))}"
            )
        for cv, s in (self.sigma or {}).items():
            if not np.isfinite(s) or s < 0:
                raise ScenarioError(f"excitation sigma for {cv}={s!r} must be finite and >= 0")
        if self.prbs_hold < 1:
            raise ScenarioError(f"prbs_hold={self.prbs_hold} must be >= 1 sample")

    @classmethod
    def step(cls, cv: str | None = None, to: float | None = None, at: float = 1.0) -> Excitation:
        return cls(kind="step", sigma={}, step_cv=cv, step_to=to, step_at=at)

    def sigmas(self, model: ProcessModel) -> dict[str, float]:
        """The dither / PRBS amplitude of every CV of ``model``, model units."""
        if self.sigma is not None:
            for cv in self.sigma:
                model.output_index(cv)  # names must exist
            return {v.name: float(self.sigma.get(v.name, 0.0)) for v in model.outputs}
        given = model.experiment.dither if model.experiment else {}
        return {v.name: given.get(v.name, DEFAULT_DITHER_SHARE * v.range) for v in model.outputs}

    def step_target(self, model: ProcessModel) -> tuple[str, float]:
        """(stepped CV, new set-point in engineering units) for ``model``."""
        exp = model.experiment
        cv = self.step_cv or (exp and exp.step_cv) or model.output_names[0]
        var = model.outputs[model.output_index(cv)]
        if self.step_to is not None:
            return cv, float(self.step_to)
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
        n_blocks = -(-n // self.prbs_hold)
        signs = rng.choice([-1.0, 1.0], size=(n_blocks, ny))
        return r + np.repeat(signs, self.prbs_hold, axis=0)[:n] * sig

    def to_dict(self, model: ProcessModel | None = None) -> dict:
        """Settings as recorded in data files (resolved for ``model`` when given)."""
        d: dict = {"kind": self.kind}
        if self.kind == "step":
            cv, to = self.step_target(model) if model else (self.step_cv, self.step_to)
            d.update(cv=cv, to=to, at=self.step_at)
        else:
            d["sigma"] = self.sigmas(model) if model else self.sigma
            if self.kind == "prbs":
                d["hold"] = self.prbs_hold
        return d


@dataclass(frozen=True)
class Disturbance:
    """An unmeasured disturbance added to one CV at the plant output.

    ``kind="step"`` adds ``size`` from time ``at`` on; ``kind="drift"`` adds ``size``·(t − at)
    (``size`` per time unit) from ``at`` on. Units are the CV's model units.
    """

    cv: str
    kind: Literal["step", "drift"]
    at: float
    size: float

    def __post_init__(self) -> None:
        if self.kind not in ("step", "drift"):
            raise ScenarioError(f"disturbance kind {self.kind!r} must be 'step' or 'drift'")
        if not (np.isfinite(self.at) and np.isfinite(self.size)):
            raise ScenarioError(f"disturbance on {self.cv}: time and size must be finite")

    @classmethod
    def parse(cls, text: str) -> Disturbance:
        """Parse ``CV:step@T=SIZE`` or ``CV:drift@T=RATE`` (T in the model time unit)."""
        try:
            cv, rest = text.split(":", 1)
            kind, rest = rest.split("@", 1)
            at, size = rest.split("=", 1)
            return cls(cv.strip(), kind.strip(), float(at), float(size))  # type: ignore[arg-type]
        except ValueError:
            raise ScenarioError(
                f"disturbance {text!r} is not of the form CV:step@T=SIZE or CV:drift@T=RATE"
            ) from None

    def signal(self, t: np.ndarray) -> np.ndarray:
        active = t >= self.at
        if self.kind == "step":
            return np.where(active, self.size, 0.0)
        return np.where(active, self.size * (t - self.at), 0.0)

    def to_dict(self) -> dict:
        return {"cv": self.cv, "kind": self.kind, "at": self.at, "size": self.size}
