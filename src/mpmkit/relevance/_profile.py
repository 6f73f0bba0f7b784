"""The operating profile a loop is meant to handle: set-point changes and disturbances.

What a mismatch costs depends on what the loop does. The excitation dither is not that: a
white set-point cannot be followed at all, and that unfollowable part hides every mismatch.
The profile here is

- **set-point changes**: each CV's set-point holds a level for a random time (mean
  ``hold`` samples, geometric) and then jumps to a new level drawn from N(0, σ_r²). Its
  autocovariance is σ_r² (1 − 1/hold)^|k|, that of an AR(1) process, so its cost is that of
  r = σ_r √(1 − a²) / (1 − a z⁻¹) w with a = 1 − 1/hold and w unit white noise;
- **disturbances**: an output disturbance per CV, v = σ_v / A(z⁻¹) w (the noise model a
  diagnosis fits, `mpmkit.detection` rows' ``noise_sigma`` and ``ar``).

Defaults: σ_r = 5 % of the CV's range (its limits), a hold of five prediction horizons
(the horizon is the settling time the controller was designed for), no disturbance. The
analysis is that of the MPC with no constraint active, so the default set-point σ are
scaled down, all by one factor, until the nominal loop's MVs and CVs (and, for an impact,
those of the loop on the plant estimate) stay within their limits at four standard
deviations (`OperatingProfile.within_limits`). The cost's relative
rise does not depend on that factor where no constraint acts (the loop is linear); a
profile the user gives is kept as given.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from mpmkit.errors import SettingsError
from mpmkit.models import ProcessModel

__all__ = ["DEFAULT_HOLD_HORIZONS", "DEFAULT_SETPOINT_SHARE", "Disturbance", "OperatingProfile"]

#: Default set-point step size: this share of each CV's range (high − low limit), as σ.
DEFAULT_SETPOINT_SHARE = 0.05

#: Default mean hold of a set-point, in prediction horizons.
DEFAULT_HOLD_HORIZONS = 5.0


@dataclass(frozen=True)
class Disturbance:
    """An output disturbance v = σ / A(z⁻¹) w on one CV (model units).

    Examples
    --------
    >>> Disturbance(0.05).ar
    (1.0,)
    """

    sigma: float
    ar: tuple[float, ...] = (1.0,)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma) and self.sigma >= 0):
            raise SettingsError(f"disturbance sigma={self.sigma!r} must be a finite number >= 0")
        if not self.ar or self.ar[0] != 1.0 or not all(math.isfinite(a) for a in self.ar):
            raise SettingsError(f"disturbance ar={self.ar!r} must start with 1 and be finite")

    def shaping(self, w: np.ndarray) -> np.ndarray:
        """σ / A(e^{−jω}) at ``w`` rad/sample."""
        zi = np.exp(-1j * w)
        a = np.polyval(np.asarray(self.ar[::-1], dtype=float), zi)
        return self.sigma / a


def _excursions(lc, P: np.ndarray, F: np.ndarray, from_setpoints: bool = True) -> np.ndarray:
    """Variance of every MV and CV about the operating point in the loop of ``lc`` on
    ``P``, driven by the set-points shaped by ``F`` (or, ``from_setpoints`` False, by output
    disturbances shaped by ``F``)."""
    w = lc.w
    z1 = (1.0 - np.exp(-1j * w))[:, None, None]
    K = lc.Kr if from_setpoints else lc.Ky
    Tu = (lc.loop(P) @ K) / z1 * F[:, None, :]
    Ty = P @ Tu if from_setpoints else P @ Tu + np.eye(P.shape[1]) * F[:, None, :]
    var_u = np.trapezoid(np.sum(np.abs(Tu) ** 2, axis=2), w, axis=0) / math.pi
    var_y = np.trapezoid(np.sum(np.abs(Ty) ** 2, axis=2), w, axis=0) / math.pi
    return np.concatenate([var_u, var_y])


@dataclass(frozen=True)
class OperatingProfile:
    """Set-point changes and disturbances the loop is meant to handle.

    Parameters
    ----------
    setpoint_std : mapping CV → float, optional
        σ of each CV's set-point levels, model units. Default `DEFAULT_SETPOINT_SHARE` of
        the CV's range; a CV left out keeps its default, 0 holds it still.
    hold : float, optional
        Mean time a set-point holds, in samples. Default `DEFAULT_HOLD_HORIZONS` × the
        MPC's prediction horizon.
    disturbances : mapping CV → Disturbance
        Output disturbances driven through the loop (default none).

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> p = OperatingProfile().resolve(wood_berry(), horizon=40)
    >>> p.hold, round(p.setpoint_std["XD"], 3)
    (200.0, 0.5)
    """

    setpoint_std: Mapping[str, float] | None = None
    hold: float | None = None
    disturbances: Mapping[str, Disturbance] = field(default_factory=dict)
    #: The factor `within_limits` scaled the default set-point σ by (1: none).
    scale: float = 1.0
    #: The CVs whose σ the user gave (never scaled).
    given: tuple[str, ...] = ()
    #: Every default filled in (`resolve`).
    resolved: bool = False

    def resolve(self, model: ProcessModel, horizon: int) -> OperatingProfile:
        """The profile with every default filled in for ``model`` and ``horizon``."""
        if self.resolved:
            return self
        given = dict(self.setpoint_std or {})
        unknown = sorted((set(given) | set(self.disturbances)) - set(model.output_names))
        if unknown:
            raise SettingsError(
                f"operating profile names {unknown}; model {model.name} has CVs "
                f"{model.output_names}"
            )
        std = {
            v.name: float(given.get(v.name, DEFAULT_SETPOINT_SHARE * v.range))
            for v in model.outputs
        }
        bad = {k: s for k, s in std.items() if not (math.isfinite(s) and s >= 0)}
        if bad:
            raise SettingsError(f"set-point σ must be finite and >= 0: {bad}")
        hold = float(self.hold if self.hold is not None else DEFAULT_HOLD_HORIZONS * horizon)
        if not (math.isfinite(hold) and hold > 1):
            raise SettingsError(f"hold={hold!r} must be a finite number of samples > 1")
        given = tuple(sorted(set(self.given) | set(given)))
        return OperatingProfile(std, hold, dict(self.disturbances), self.scale, given, True)

    def within_limits(self, lc, margin: float = 4.0, plants=()) -> OperatingProfile:
        """This (resolved) profile with its default set-point σ scaled down, one factor for
        all, until the loop of ``lc`` (`LinearController`) on the model as plant, and on each
        of ``plants`` (frequency responses, `LinearController.plant_response`: a plant
        estimate), keeps every MV and CV ``margin`` standard deviations from its limits,
        from the operating point. Given σ are kept; a profile already scaled is returned as
        it is."""
        model = lc.model
        if self.scale != 1.0 or set(self.given) >= set(model.output_names):
            return self
        Fr, Fv = self.shaping(model, lc.w)
        room = np.array(
            [min(v.op - v.low, v.high - v.op) for v in (*model.inputs, *model.outputs)]
        )
        factor = 1.0
        for P in (lc.plant_response(model.G), *plants):
            var_r = _excursions(lc, P, Fr)
            var_v = 0.0 if Fv is None else _excursions(lc, P, Fv, from_setpoints=False)
            # margin² (s² var_r + var_v) ≤ room²: the disturbances' share is not scaled
            left = np.maximum((room / margin) ** 2 - var_v, 0.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                s = np.sqrt(left / var_r)
            factor = min(factor, *[x for x in s if math.isfinite(x)])
        factor = max(factor, 1e-3)
        if factor >= 1.0:
            return self
        std = {k: (s if k in self.given else s * factor) for k, s in self.setpoint_std.items()}
        return OperatingProfile(std, self.hold, dict(self.disturbances), factor, self.given, True)

    def shaping(self, model: ProcessModel, w: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Diagonal shaping filters at ``w`` (rad/sample): set-points (n_w, ny) and
        disturbances (n_w, ny) or None. Call on a `resolve` d profile."""
        a = 1.0 - 1.0 / self.hold
        zi = np.exp(-1j * w)
        base = math.sqrt(1.0 - a * a) / (1.0 - a * zi)
        std = np.array([self.setpoint_std[n] for n in model.output_names])
        Fr = base[:, None] * std[None, :]
        if not self.disturbances:
            return Fr, None
        Fv = np.zeros((w.size, len(model.outputs)), dtype=complex)
        for i, name in enumerate(model.output_names):
            if name in self.disturbances:
                Fv[:, i] = self.disturbances[name].shaping(w)
        return Fr, Fv

    def with_disturbances(self, rows: Sequence[Mapping]) -> OperatingProfile:
        """The profile with the noise models of a diagnosis's rows (``output``,
        ``noise_sigma``, ``ar``) as its disturbances."""
        dist = {
            r["output"]: Disturbance(float(r["noise_sigma"]), tuple(float(a) for a in r["ar"]))
            for r in rows
            if r.get("noise_sigma") is not None and r.get("ar")
        }
        return OperatingProfile(
            self.setpoint_std, self.hold, dist, self.scale, self.given, self.resolved
        )

    def to_dict(self) -> dict:
        return {
            "setpoint_std": dict(self.setpoint_std or {}),
            "setpoint_scale": self.scale,
            "hold_samples": self.hold,
            "disturbances": {
                k: {"sigma": d.sigma, "ar": list(d.ar)} for k, d in self.disturbances.items()
            },
        }
