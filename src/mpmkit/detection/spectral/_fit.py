"""Parametric fit of one channel's spectral plant-model ratio (paper eq. 11).

For a model element ĝ = k e^{-θs}/(s+α) the plant is taken to be of the same form with
k_p = ρ k, pole α_p and delay θ + Δθ, so that

    Π(ω) = g_p / ĝ = ρ (jω + α)/(jω + α_p) e^{-jωΔθ}.

The data are sampled, so the fit compares the estimate with the ratio of the exact ZOH
discretisations of g_p and ĝ (which equals the continuous Π well below Nyquist and stays
exact for fractional delays). Weighted least squares over the coherent band.

Statistics (the coverage benchmark checks each):
- weights are the inverse standard errors of Π̂ **smoothed over neighbouring bins**: a
  per-bin error from a few degrees of freedom, used as its own weight, biases the fit
  toward bins whose noise happened to be small;
- Welch bins of overlapping Hann segments are correlated: the covariance from the
  Jacobian is multiplied by 1 + 2 Σ_l r_l, the residuals' correlation r_l across l
  neighbouring bins (an effective number of independent bins), and by χ²/dof, the
  residuals' own scale. A bin's standard error is that of the complex Π̂, and its real
  and imaginary parts, stacked as two residuals, carry half its variance each: with exact
  errors χ²/dof is 1/2, so the covariance takes χ²/dof as it is (floored at 1 it would
  make the gain intervals √2 too wide);
- the delay profile's limit keeps that floor, √2 on the conservative side: a weakly
  excited channel's delay profile has local minima, and the wider limit keeps a wrong
  direction from clearing it;
- the delay interval comes from the profile of the cost over Δθ (never a Wald interval,
  so it stays honest at the bound θ_p = 0 and across the kinks at whole samples).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage, optimize

from mpmkit.detection._estimate import ChannelEstimate
from mpmkit.detection._gates import Evidence, apply_gates
from mpmkit.detection._ratio import RatioModel, ratio_response
from mpmkit.detection._verdicts import ChannelFit, Tolerances, Verdict, judge
from mpmkit.detection.timedomain import crossing, inverse_curvature
from mpmkit.models import Element

__all__ = [
    "ChannelFit",
    "Tolerances",
    "Verdict",
    "estimate_channel",
    "fit_channel",
    "ratio_response",
]

#: Bins over which the standard errors are smoothed into weights.
WEIGHT_SMOOTHING = 9
#: Neighbouring-bin lags whose residual correlation widens the covariance.
BIN_LAGS = 3


def smoothed_weights(stderr: np.ndarray, width: int = WEIGHT_SMOOTHING) -> np.ndarray:
    """1 / (standard error smoothed geometrically over ``width`` neighbouring bins).

    Returns
    -------
    array
        The weights.

    Examples
    --------
    >>> import numpy as np
    >>> smoothed_weights(np.full(20, 0.5))[:3]
    array([2., 2., 2.])
    """
    if stderr.size < 3:
        return 1.0 / stderr
    w = min(width, stderr.size)
    return 1.0 / np.exp(ndimage.uniform_filter1d(np.log(stderr), w, mode="nearest"))


def bin_correlation_factor(resid: np.ndarray, lags: int = BIN_LAGS) -> float:
    """1 + 2 Σ_l r_l of weighted complex residuals across neighbouring bins (≥ 1).

    Returns
    -------
    float
        The factor, at least 1.

    Examples
    --------
    >>> import numpy as np
    >>> r = np.random.default_rng(0).standard_normal(200) + 0j
    >>> bool(1.0 <= bin_correlation_factor(r) < 1.5)
    True
    """
    r = resid - resid.mean()
    den = float(np.real(np.vdot(r, r)))
    if r.size <= 2 * lags or den <= 0:
        return 1.0
    acf = [float(np.real(np.vdot(r[:-k], r[k:]))) / den for k in range(1, lags + 1)]
    return max(1.0 + 2.0 * sum(acf), 1.0)


def _delay_starts(ratio, element, ts, pi_hat, wts) -> list[tuple[float, float]]:
    """Δθ by a grid with α_p = α (ρ by linear least squares), refined around the best few."""
    theta_m = element.theta
    b = pi_hat * wts

    def delay_cost(dth: float) -> tuple[float, float]:
        a = ratio(1.0, element.alpha, dth) * wts
        rho = float(np.real(np.vdot(a, b)) / np.real(np.vdot(a, a)))
        return float(np.sum(np.abs(b - rho * a) ** 2)), rho

    step = ts / 4
    grid = np.arange(-theta_m, theta_m + 20 * ts + step / 2, step)
    costs = np.array([delay_cost(d)[0] for d in grid])
    starts = []
    for k in np.argsort(costs)[:3]:
        r = optimize.minimize_scalar(
            lambda d: delay_cost(d)[0],
            bounds=(max(grid[k] - step, -theta_m), grid[k] + step),
            method="bounded",
            options={"xatol": 1e-4 * ts},
        )
        starts.append((float(r.x), delay_cost(float(r.x))[1]))
    return starts


def _profile_interval(resid, x_opt, lower, k: int, limit: float, span: float, step0: float):
    """{x_k : min over the others of the cost − cost_min ≤ limit}, walking out both ways."""
    others = [m for m in range(x_opt.size) if m != k]
    cost0 = float(np.sum(resid(x_opt) ** 2))

    def profile(v: float, start: np.ndarray) -> tuple[float, np.ndarray]:
        def sub(o):
            x = x_opt.copy()
            x[others] = o
            x[k] = v
            return resid(x)

        lo = lower[others]
        s = optimize.least_squares(sub, np.maximum(start, lo + 1e-12), bounds=(lo, np.inf))
        return float(np.sum(s.fun**2)) - cost0, s.x

    ends = []
    for sign in (-1.0, 1.0):
        bound = lower[k] if sign < 0 else x_opt[k] + span
        prev, prev_v, start, step = x_opt[k], 0.0, x_opt[others], step0
        end = bound
        while True:
            v_at = prev + sign * step
            if (v_at - bound) * sign >= 0:
                val, _ = profile(bound, start)
                end = bound if val <= limit else crossing(prev, prev_v, bound, val, limit)
                break
            val, start = profile(v_at, start)
            if val > limit:
                end = crossing(prev, prev_v, v_at, val, limit)
                break
            prev, prev_v, step = v_at, val, step * 1.5
        ends.append(end)
    return ends[0], ends[1]


def _widen_by_scan(ratio, element, pi_hat, wts, ts, fit, interval, limit):
    """Widen a local delay interval to every other region of the profile below the limit.

    The profile over Δθ (in samples) is scanned at half-sample steps over the whole range,
    with ρ by linear least squares and α_p by a bounded one-dimensional search at each
    point, so a second minimum of a weakly excited channel is not missed.
    ``fit`` is (cost at the optimum, α_p, Δθ in samples, α_p search span).
    """
    cost0, alpha_p, dth_s, span_a = fit
    b = pi_hat * wts

    def cost(d: float, a_p: float) -> float:
        a = ratio(1.0, a_p, d * ts) * wts
        rho = float(np.real(np.vdot(a, b)) / np.real(np.vdot(a, a)))
        return float(np.sum(np.abs(b - rho * a) ** 2))

    grid = np.arange(-element.theta / ts, dth_s + 40.0 + 0.25, 0.5)
    vals = np.empty(grid.size)
    for n, d in enumerate(grid):
        r = optimize.minimize_scalar(
            lambda a_p, d=d: cost(d, a_p),
            bounds=span_a,
            method="bounded",
            options={"xatol": 1e-3 * (span_a[1] - span_a[0])},
        )
        vals[n] = min(float(r.fun), cost(d, alpha_p)) - cost0
    lo, hi = interval
    for n in np.flatnonzero(vals <= limit):
        if grid[n] < lo:
            lo = grid[0] if n == 0 else crossing(grid[n], vals[n], grid[n - 1], vals[n - 1], limit)
        elif grid[n] > hi:
            last = n == grid.size - 1
            hi = grid[-1] if last else crossing(grid[n], vals[n], grid[n + 1], vals[n + 1], limit)
    return lo, hi


def _least_squares(resid, starts, element, scale_a, ts, integrating, lower):
    """Refine (ρ, α_p, Δθ) from each start; the best start first, others when it fits badly."""
    sol = None
    factors = (1.0,) if integrating else (1.0, 0.8, 1.25)
    for n_try, (dth0, rho0, factor) in enumerate((d, r, f) for d, r in starts for f in factors):
        x0 = np.maximum(
            np.array([rho0, factor * element.alpha / scale_a, dth0 / ts]), lower + 1e-12
        )
        trial = optimize.least_squares(resid, x0, bounds=(lower, np.inf), x_scale="jac")
        if sol is None or trial.cost < sol.cost:
            sol = trial
        if n_try == 0 and 2 * sol.cost / max(sol.fun.size - 3, 1) < 1.5:
            break
    return sol


def estimate_channel(
    element: Element,
    omega: np.ndarray,
    pi_hat: np.ndarray,
    stderr: np.ndarray,
    ts: float,
    tol: Tolerances | None = None,
    omega_min: float | None = None,
    length: float = math.nan,
) -> ChannelEstimate:
    """Fit (ρ, α_p, Δθ) to Π̂ over the given frequencies (weighted least squares).

    Parameters
    ----------
    element : Element
        The model's element of this channel.
    omega, pi_hat, stderr : (n,) arrays
        The coherent band (rad per time unit), the ratio estimate and its standard error.
    ts : float
        Sample time, time unit.
    tol : Tolerances
        Tolerances and confidence level (of the delay's profile interval).
    omega_min : float, optional
        Lowest frequency the data resolve (default ``omega.min()``): a model pole well below
        it makes the channel integrating for the purposes of the verdicts.
    length : float
        Record length (time unit).

    Returns
    -------
    ChannelEstimate
        (ρ, α_p, Δθ), covariance, the delay's profile interval and χ²/dof; no estimate
        (``missing``) with fewer than 4 usable frequencies.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e, w = Element(2.0, 0.01, 30.0), np.geomspace(1e-3, 0.2, 12)
    >>> pi = ratio_response(e, w, 10.0, 1.3, 0.01, 0.0)
    >>> est = estimate_channel(e, w, pi, np.full(12, 0.01), 10.0, length=1e5)
    >>> round(float(est.rho), 4), round(float(est.dtheta), 4)
    (1.3, 0.0)
    """
    tol = tol or Tolerances()
    ok = np.isfinite(pi_hat) & np.isfinite(stderr) & (stderr > 0)
    omega, pi_hat, stderr = omega[ok], pi_hat[ok], stderr[ok]
    w_low = float(omega.min()) if omega_min is None and omega.size else (omega_min or 0.0)
    integrating = element.alpha < tol.pole * w_low
    if omega.size < 4:
        return ChannelEstimate.none(integrating, "fewer than 4 coherent frequencies")
    band = (omega, pi_hat, smoothed_weights(stderr))
    x, cov, chi2, delay_ci = _fit_ratio(element, band, ts, tol, w_low, integrating)
    return ChannelEstimate(
        integrating, *x, cov, delay_ci=delay_ci, length=length, chi2_dof=chi2, n_points=omega.size
    )


def _fit_ratio(element: Element, band: tuple, ts: float, tol: Tolerances, w_low: float,
               integrating: bool):  # fmt: skip
    """(ρ, α_p, Δθ), their covariance, χ²/dof and the delay's profile interval from the
    weighted least squares over ``band`` = (ω, Π̂, weights)."""
    omega, pi_hat, wts = band
    ratio = RatioModel(element, omega, ts, integrating)
    starts = _delay_starts(ratio, element, ts, pi_hat, wts)
    scale_a = max(element.alpha, w_low, 1e-3)

    def resid(p: np.ndarray) -> np.ndarray:
        r = (pi_hat - ratio(p[0], p[1] * scale_a, p[2] * ts)) * wts
        return np.concatenate([r.real, r.imag])

    lower = np.array([-np.inf, 0.0, -element.theta / ts])
    sol = _least_squares(resid, starts, element, scale_a, ts, integrating, lower)
    cov, chi2, corr = _covariance(sol, scale_a, ts)
    rho, alpha_p, dtheta = sol.x[0], sol.x[1] * scale_a, sol.x[2] * ts
    # the profile of the cost over Δθ: Δcost ≤ z² × the covariance's inflation, with χ²/dof
    # floored at 1 (module docstring)
    limit = tol.z**2 * max(chi2, 1.0) * corr
    lo_s, hi_s = _profile_interval(resid, sol.x, lower, 2, limit, span=40.0, step0=0.05)
    span_a = (0.0, 3 * max(alpha_p, w_low)) if integrating else (alpha_p / 20, alpha_p * 20)
    fit = (float(np.sum(sol.fun**2)), alpha_p, sol.x[2], span_a)
    lo_s, hi_s = _widen_by_scan(ratio, element, pi_hat, wts, ts, fit, (lo_s, hi_s), limit)
    return (rho, alpha_p, dtheta), cov, chi2, (lo_s * ts, hi_s * ts)


def _covariance(sol, scale_a: float, ts: float) -> tuple[np.ndarray, float, float]:
    """The covariance of (ρ, α_p, Δθ) from the Jacobian, scaled by χ²/dof and the
    bins' correlation (module docstring); also χ²/dof and that correlation factor."""
    J = sol.jac
    dof = max(J.shape[0] - 3, 1)
    chi2 = float(np.sum(sol.fun**2)) / dof
    half = sol.fun.size // 2
    corr = bin_correlation_factor(sol.fun[:half] + 1j * sol.fun[half:])
    cov_s = inverse_curvature(J) * chi2 * corr
    D = np.diag([1.0, scale_a, ts])
    return D @ cov_s @ D, chi2, corr


def fit_channel(
    element: Element,
    omega: np.ndarray,
    pi_hat: np.ndarray,
    stderr: np.ndarray,
    ts: float,
    tol: Tolerances | None = None,
    omega_min: float | None = None,
    length: float = math.nan,
) -> ChannelFit:
    """Fit (ρ, α_p, Δθ) to Π̂ (`estimate_channel`), judge it and apply the delay's gates.

    The parameters are those of `estimate_channel`. The delay read off the phase is
    withheld at the bound θ_p = 0 and where the gain ratio is weakly estimated
    (`mpmkit.detection._gates`).

    Returns
    -------
    ChannelFit
        The fit with its Table 2 verdicts.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e, w = Element(2.0, 0.01, 30.0), np.geomspace(1e-3, 0.2, 12)
    >>> pi = ratio_response(e, w, 10.0, 1.3, 0.01, 0.0)
    >>> fit_channel(e, w, pi, np.full(12, 0.01), 10.0, length=1e5).gain.verdict
    'higher'
    """
    tol = tol or Tolerances()
    est = estimate_channel(element, omega, pi_hat, stderr, ts, tol, omega_min, length)
    fit = judge(element, est, tol, ts)
    return apply_gates(fit, Evidence(element, tol, ts, delay_from_phase=True))
