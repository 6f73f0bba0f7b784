"""Profile-likelihood intervals of the gain and time-constant ratios, and the cost at a
tolerance edge.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy import optimize

import mpmkit.detection.timedomain._linalg as _linalg
from mpmkit.detection.timedomain._linalg import crossing
from mpmkit.detection.timedomain._model import RowModel, _full_bounds, _jacobian
from mpmkit.verdicts import INCONCLUSIVE, Tolerances, gain_verdict, time_constant_verdict

__all__ = ["edge_cost"]


#: The profile's first steps, in Wald standard errors of the log ratio (its crossings are
#: read on the root of the cost, exact where the cost is quadratic).
PROFILE_STEP = 1.5


#: The profile walks out to at most this many Wald standard errors of the log ratio (an
#: interval still open there is open: that side is not bounded by the data).
PROFILE_REACH = 12.0


def _log_ratio(model: RowModel, theta: np.ndarray, covs: tuple, c: int, kind: str):
    """The log of channel ``c``'s gain (``kind="gain"``) or time-constant ratio and its Wald
    variance with and without the noise model's coefficients (``covs`` = (cov,
    cov_fixed))."""
    cov, cov_fixed = covs
    k_rho, k_s = 3 * c, 3 * c + 1
    rho, s = theta[k_rho], theta[k_s]
    integrating = model.integrating[c]
    log_am = 0.0 if integrating else math.log(model.el[c].alpha)
    # log K_p/K_m = log|ρ| + log α − s: gradient (1/ρ, −1); log τ_p/τ_m = log α − s; an
    # integrating channel's gain ratio is ρ itself (its pole is judged on its own bound,
    # and may be unidentifiable: its infinite variance must not enter as 0·∞)
    if kind == "gain" and integrating:
        var = float(cov[k_rho, k_rho]) / rho**2
        var_fixed = float(cov_fixed[k_rho, k_rho]) / rho**2
    else:
        grad = np.array([1.0 / rho, -1.0]) if kind == "gain" else np.array([0.0, -1.0])
        blk = np.ix_([k_rho, k_s], [k_rho, k_s])
        var = float(grad @ cov[blk] @ grad)
        var_fixed = float(grad @ cov_fixed[blk] @ grad)
    if kind == "dynamics":
        center = log_am - s
    else:
        center = math.log(abs(rho)) + (0.0 if integrating else log_am - s)
    return center, var, var_fixed


def _profile_ratios(
    model: RowModel,
    theta: np.ndarray,
    cov_fixed: np.ndarray,
    cov: np.ndarray,
    c: int,
    sigma2: float,
    tol: Tolerances,
) -> tuple[list, list]:
    """Profile-likelihood intervals of the static-gain ratio K_p/K_m and of the
    time-constant ratio τ_p/τ_m of channel ``c``: [(95 % interval), (interval at the
    direction level)] each, or ``[]`` where the Wald interval stands.

    A ratio whose Wald relative standard error is above ``tol.max_relative_error`` is too
    weakly excited for that interval: the cost is far from quadratic in it (K_p/K_m =
    ρ α/α_p divides by a poorly known pole), and the Wald interval under-covers. It gets
    a profile when its Wald interval would decide its verdict (elsewhere the profile
    could only confirm ``inconclusive``, at a few tenths of a second each):
    the log ratio is fixed, every other parameter fitted again within the fit's bounds
    with the full nonlinear model (`_ratio_walk`), and the interval read where the cost
    has risen by z²σ². The noise model's coefficients stay fixed in the profile; the
    limit is scaled by the Wald variance ratio with and without them (``cov`` /
    ``cov_fixed``, at least 1) so their uncertainty is carried as in the Wald interval.
    Not on a long record (`LONG_RECORD`): scipy's fit keeps several n × p Jacobians,
    and a year's ratios are not weak.
    """
    rho = theta[3 * c]
    if rho == 0 or model.target.size > _linalg.LONG_RECORD:
        return [], []
    integrating = model.integrating[c]
    out = []
    for kind in ("gain",) if integrating else ("gain", "dynamics"):
        center, var, var_fixed = _log_ratio(model, theta, (cov, cov_fixed), c, kind)
        se = math.sqrt(var) if math.isfinite(var) and var > 0 else math.inf
        if not (tol.max_relative_error < se < math.inf and var_fixed > 0) or not _wald_decides(
            kind, center, se, rho < 0, tol
        ):
            out.append([])
            continue
        # held fixed, the noise model's coefficients make the cost rise as σ²δ²/var_fixed:
        # the limit z²σ² var/var_fixed (≥ 1) reaches the Wald width z√var, which carries
        # their uncertainty
        scale = var / var_fixed
        limits = [z * z * sigma2 * scale for z in (tol.z, tol.z_direction)]
        walks = [
            _ratio_walk(model, theta, c, kind, center, sign * PROFILE_STEP * se, max(limits))
            for sign in (-1.0, 1.0)
        ]
        cis = [_walk_interval(walks, center, lim) for lim in limits]
        if kind == "gain" and rho < 0:
            cis = [(-hi, -lo) for lo, hi in cis]
        out.append(cis)
    return out[0], (out[1] if len(out) > 1 else [])


def _model_start(model: RowModel, theta: np.ndarray) -> np.ndarray:
    """``theta`` with every channel at the model's own values (gain ratio ±1 with the
    fitted sign, the model's pole and delay), the start of `edge_cost`'s refit; the
    nuisance (constants, free responses) refitted there by linear least squares.

    The optimum's nuisance does not carry over: a free response e^{−α t} at a fast fitted
    pole is gone after the warm-up, so its coefficient can be huge (−1.7e156 on a mill day
    under coloured disturbances) and, at the model's slower pole, overflow the residual."""
    null = theta.copy()
    nc = len(model.el)
    for q, e in enumerate(model.el):
        null[3 * q : 3 * q + 3] = (
            math.copysign(1.0, theta[3 * q]) if theta[3 * q] else 1.0,
            (e.alpha if len(e.parts) > 1 else 0.0) if model.integrating[q] else math.log(e.alpha),
            0.0,
        )
    if null.size > 3 * nc:
        null[3 * nc :] = 0.0
        N = model.nuisance(null[1 : 3 * nc : 3])
        null[3 * nc :] = np.linalg.lstsq(N, model.residual_full(null), rcond=None)[0]
    return null


def edge_cost(model: RowModel, theta: np.ndarray, c: int, kind: str, value: float) -> float:
    """The rise in cost (SSR) from the optimum ``theta`` when channel ``c``'s static-gain
    ratio (``kind="gain"``; the integrator-gain ratio of an integrating channel) or
    time-constant ratio (``"dynamics"``) is held at ``value`` and every other parameter is
    fitted again, started from the model's own values (`_model_start`).

    A direction is only as sure as the data's rejection of its tolerance edge: the Wald
    interval and the profile walk look from the optimum, and miss a basin nearer the model.

    Returns
    -------
    float
        The rise in cost (not scaled by σ²).

    Examples
    --------
    >>> from mpmkit.detection.timedomain._model import _example_row
    >>> model, theta = _example_row()
    >>> bool(edge_cost(model, theta, 0, "gain", 1.5) > 0)
    True
    """
    k_rho, k_s = 3 * c, 3 * c + 1
    integrating = model.integrating[c]
    log_am = 0.0 if integrating else math.log(model.el[c].alpha)
    lo, hi = _full_bounds(model, theta.size)
    null = _model_start(model, theta)
    fixed = k_s if kind == "dynamics" else k_rho
    free = [m for m in range(theta.size) if m != fixed]

    def full(p: np.ndarray) -> np.ndarray:
        t = null.copy()
        t[free] = p
        if kind == "dynamics":
            t[k_s] = log_am - math.log(value)
        else:  # K_p/K_m = ρ α_m/α_p, so ρ = value · α_p/α_m
            t[k_rho] = value if integrating else value * math.exp(min(t[k_s] - log_am, 700.0))
        return t

    def jac(p: np.ndarray) -> np.ndarray:
        t = full(p)
        J = _jacobian(model, t)
        if kind == "gain" and not integrating:
            J[:, k_s] += t[k_rho] * J[:, k_rho]  # ∂ρ/∂s = ρ along the tie
        return J[:, free]

    f_lo, f_hi = lo[free], hi[free]
    if not np.all(np.isfinite(model.residual_full(full(np.clip(null[free], f_lo, f_hi))))):
        return 0.0  # no refit from here: no rise shown, so no direction rests on this edge
    sol = optimize.least_squares(
        lambda p: model.residual_full(full(p)),
        np.clip(null[free], f_lo + 1e-12, f_hi - 1e-12),
        jac=jac,
        bounds=(f_lo, f_hi),
        method="trf",
        x_scale="jac",
        ftol=min(1e-6, 0.004 / max(model.target.size, 1)),
    )
    ssr0 = float(np.sum(model.residual_full(theta) ** 2))
    return max(float(np.sum(model.residual_full(full(sol.x)) ** 2)) - ssr0, 0.0)


def _walk_interval(walks: list, center: float, limit: float) -> tuple[float, float]:
    """The ratio interval where the two walks out of the log-ratio optimum ``center``
    cross ``limit``, read on the root of the cost (linear in the log ratio where the cost
    is quadratic); a walk that never crosses leaves its side open (0 or ∞)."""
    ends = []
    for pts in walks:
        end = math.inf * math.copysign(1.0, pts[-1][0] - center)
        for (x0, v0), (x1, v1) in itertools.pairwise(pts):
            if v1 > limit:
                end = crossing(x0, math.sqrt(max(v0, 0.0)), x1, math.sqrt(v1), math.sqrt(limit))
                break
        ends.append(end)
    return tuple(math.exp(min(e, 700.0)) if e < math.inf else math.inf for e in ends)


def _wald_decides(kind: str, center: float, se: float, negative: bool, tol: Tolerances) -> bool:
    """Whether the Wald interval of a ratio (log ratio ``center`` ± ``se``; the gain's on
    the ratio itself, as `judge` forms it) would give a verdict."""
    if not (se < 50 and abs(center) < 700):
        return False  # an interval this wide decides nothing (and e^x would overflow)
    r = math.exp(center)
    if kind == "gain":
        g = -r if negative else r
        ci = (g - tol.z * r * se, g + tol.z * r * se)
        return gain_verdict(g, *ci, tol) != INCONCLUSIVE
    ci = (r * math.exp(-tol.z * se), r * math.exp(tol.z * se))
    return time_constant_verdict(r, *ci, tol) != INCONCLUSIVE


class _Tied:
    """Channel ``c``'s gain or time-constant ratio (``kind``) tied to a given log value x,
    the other parameters free: the full parameter vector and its Jacobian along the tie."""

    def __init__(self, model: RowModel, theta: np.ndarray, c: int, kind: str) -> None:
        self.model, self.theta, self.kind = model, theta, kind
        self.k_rho, self.k_s = 3 * c, 3 * c + 1
        self.sgn = 1.0 if theta[self.k_rho] > 0 else -1.0
        self.integrating = model.integrating[c]
        self.log_am = 0.0 if self.integrating else math.log(model.el[c].alpha)
        fixed = self.k_s if kind == "dynamics" else self.k_rho
        self.free = [m for m in range(theta.size) if m != fixed]

    def tie(self, t: np.ndarray, x: float) -> np.ndarray:
        k_rho, k_s, log_am = self.k_rho, self.k_s, self.log_am
        if self.kind == "gain":
            t[k_rho] = self.sgn * math.exp(
                min(x if self.integrating else x - log_am + t[k_s], 700.0)
            )
        else:
            t[k_s] = log_am - x
        return t

    def full(self, p: np.ndarray, x: float) -> np.ndarray:
        t = self.theta.copy()
        t[self.free] = p
        return self.tie(t, x)

    def jac(self, p: np.ndarray, x: float) -> np.ndarray:
        t = self.full(p, x)
        J = _jacobian(self.model, t)
        if self.kind == "gain" and not self.integrating:
            J[:, self.k_s] += t[self.k_rho] * J[:, self.k_rho]  # ∂ρ/∂s = ρ along the tie
        return J[:, self.free]


def _ratio_walk(
    model: RowModel,
    theta: np.ndarray,
    c: int,
    kind: str,
    center: float,
    step0: float,
    top: float,
) -> list[tuple[float, float]]:
    """(log ratio, profile cost − SSR at θ̂) from the optimum out to ``top`` on one side.

    Each point is a bounded least-squares fit (scipy's trust-region reflective, with the
    analytic Jacobian of `_jacobian` along the tie) of every other parameter, started
    from the previous points' path. A Gauss–Newton step clipped to the bounds does not
    do: with a plant pole at α_p = 0 its clipped pole step drags the others' step, and it
    can stall well above the limit where the minimum is far below it.
    """
    tied = _Tied(model, theta, c, kind)
    free, log_am, k_s = tied.free, tied.log_am, tied.k_s
    lo, hi = _full_bounds(model, theta.size)
    ssr0 = float(np.sum(model.residual_full(theta) ** 2))
    f_lo, f_hi = lo[free], hi[free]
    pts, p = [(center, 0.0)], theta[free].copy()
    x, step, prev = center, step0, None
    while abs(x - center) < PROFILE_REACH / PROFILE_STEP * abs(step0):
        x = x + step
        if kind == "dynamics" and not lo[k_s] <= log_am - x <= hi[k_s]:
            break  # the pole's search range: that side stays open
        # warm start: the others extrapolated along the path from the last two points
        start = (
            p if prev is None else p + (p - prev[1]) * (x - pts[-1][0]) / (pts[-1][0] - prev[0])
        )
        sol = optimize.least_squares(
            lambda q, x=x: model.residual_full(tied.full(q, x)),
            np.clip(start, f_lo + 1e-12, f_hi - 1e-12),
            jac=lambda q, x=x: tied.jac(q, x),
            bounds=(f_lo, f_hi),
            method="trf",
            x_scale="jac",
            # the cost to about 0.01 σ²: the crossings are read at 3.8–9.5 σ²
            ftol=min(1e-6, 0.02 / max(model.target.size, 1)),
            xtol=1e-8,
        )
        prev = (pts[-1][0], p)
        p = sol.x
        f = 2 * float(sol.cost)
        pts.append((x, f - ssr0))
        if f - ssr0 > top:
            break
        step = step * 1.5 if len(pts) > 2 else step
    return pts
