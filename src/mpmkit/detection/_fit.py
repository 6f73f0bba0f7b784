"""Parametric fit of one channel's plant-model ratio, and the verdicts of paper Table 2.

For a model element ĝ = k e^{-θs}/(s+α) the plant is taken to be of the same form with
k_p = ρ k, pole α_p and delay θ + Δθ, so that (SPEC §5)

    Π(ω) = g_p / ĝ = ρ (jω + α)/(jω + α_p) e^{-jωΔθ}.

The data are sampled, so the fit compares the estimate with the ratio of the exact ZOH
discretisations of g_p and ĝ (which equals the continuous Π well below Nyquist and stays
exact for fractional delays). Weighted least squares over the coherent band, weights the
inverse standard errors of Π̂; covariance from the Jacobian, inflated by χ²/dof when the
residuals exceed their standard errors (model error, leakage).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import optimize, stats

from mpmkit.models import Element

__all__ = ["ChannelFit", "Tolerances", "Verdict", "fit_channel"]

GainVerdict = Literal["higher", "lower", "inverted", "none", "inconclusive"]
DynamicsVerdict = Literal["faster", "slower", "none", "inconclusive"]
DelayVerdict = Literal["longer", "shorter", "none", "inconclusive"]
Mismatch = Literal["yes", "no", "inconclusive"]


@dataclass(frozen=True)
class Tolerances:
    """Practical tolerances of the verdicts (SPEC §8).

    A direction is reported only when the whole confidence interval lies beyond the
    tolerance; ``none`` only when the whole interval lies within it; otherwise
    ``inconclusive``. Ratios are plant over model.

    Parameters
    ----------
    gain : float
        Relative tolerance on the static-gain (integrator-gain) ratio: 0.05 is ±5 %.
    time_constant : float
        Relative tolerance on the time-constant ratio τ_p/τ_m.
    delay_samples : float
        Tolerance on θ_p − θ_m, in samples.
    pole : float
        For integrating model channels: a plant pole α_p below ``pole`` × the lowest
        analysed frequency is indistinguishable from an integrator.
    confidence : float
        Two-sided confidence level of every interval.
    max_relative_error : float
        A channel whose high-frequency gain ratio ρ = k_p/k_m has a relative standard error
        above this is too weakly excited to diagnose: every verdict is ``inconclusive``.
    """

    gain: float = 0.05
    time_constant: float = 0.05
    delay_samples: float = 0.3
    pole: float = 0.1
    confidence: float = 0.95
    max_relative_error: float = 0.2

    @property
    def z(self) -> float:
        return float(stats.norm.ppf(0.5 + self.confidence / 2))


@dataclass(frozen=True)
class Verdict:
    """One parameter's verdict, estimate and confidence interval."""

    verdict: str
    estimate: float
    ci: tuple[float, float]

    def to_dict(self, name: str) -> dict:
        def clean(v: float) -> float | None:
            return None if not math.isfinite(v) else float(v)

        return {
            "verdict": self.verdict,
            name: clean(self.estimate),
            "ci": [clean(self.ci[0]), clean(self.ci[1])],
        }


@dataclass(frozen=True)
class ChannelFit:
    """Fitted ratio parameters of one channel and its Table 2 verdicts.

    ``rho`` = k_p/k_m (high-frequency gain ratio), ``alpha_p`` the plant pole (1/time unit),
    ``dtheta`` = θ_p − θ_m (time unit), with their covariance ``cov``.
    """

    integrating: bool
    rho: float
    alpha_p: float
    dtheta: float
    cov: np.ndarray
    chi2_dof: float
    n_points: int
    gain: Verdict
    dynamics: Verdict
    delay: Verdict
    mismatch: str
    reason: str = ""

    def predict(self, element: Element, omega: np.ndarray, ts: float) -> np.ndarray:
        return _ratio(element, omega, ts, self.rho, self.alpha_p, self.dtheta)


def _ratio(
    e: Element, omega: np.ndarray, ts: float, rho: float, alpha_p: float, dtheta: float
) -> np.ndarray:
    return _RatioModel(e, omega, ts)(rho, alpha_p, dtheta)


class _RatioModel:
    """Π(ω; ρ, α_p, Δθ) as the ratio of exact ZOH responses, with the model's part cached."""

    def __init__(self, e: Element, omega: np.ndarray, ts: float) -> None:
        self.e, self.ts = e, ts
        self.wts = omega * ts
        self.z = np.exp(1j * self.wts)
        self.model = e.discretize(ts).freqresp(omega)

    def __call__(self, rho: float, alpha_p: float, dtheta: float) -> np.ndarray:
        e = self.e
        d = Element(rho * e.k, max(alpha_p, 0.0), max(e.theta + dtheta, 0.0)).discretize(self.ts)
        num = (d.b0 + d.b1 / self.z) * np.exp(-1j * self.wts * d.d)
        return num / ((self.z - d.a) * self.model)


def inconclusive_fit(integrating: bool, reason: str) -> ChannelFit:
    nan = float("nan")
    v = Verdict("inconclusive", nan, (nan, nan))
    return ChannelFit(
        integrating, nan, nan, nan, np.full((3, 3), nan), nan, 0, v, v, v, "inconclusive", reason
    )


def withhold(fit: ChannelFit, reason: str) -> ChannelFit:
    """The same fit with every verdict ``inconclusive`` (estimates kept) and a reason."""
    held = [Verdict("inconclusive", v.estimate, v.ci) for v in (fit.gain, fit.dynamics, fit.delay)]
    return ChannelFit(
        **{
            **fit.__dict__,
            "gain": held[0],
            "dynamics": held[1],
            "delay": held[2],
            "mismatch": "inconclusive",
            "reason": "; ".join(r for r in (fit.reason, reason) if r),
        }
    )


def _interval_verdict(
    lo: float, hi: float, center: float, tol: float, above: str, below: str
) -> str:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "inconclusive"
    if lo > center + tol:
        return above
    if hi < center - tol:
        return below
    if lo >= center - tol and hi <= center + tol:
        return "none"
    return "inconclusive"


def fit_channel(
    element: Element,
    omega: np.ndarray,
    pi_hat: np.ndarray,
    stderr: np.ndarray,
    ts: float,
    tol: Tolerances = Tolerances(),
    omega_min: float | None = None,
) -> ChannelFit:
    """Fit (ρ, α_p, Δθ) to Π̂ over the given frequencies and apply the Table 2 tests.

    Parameters
    ----------
    element : Element
        The model's element of this channel.
    omega : (n,) array
        Angular frequencies of the coherent band, rad per time unit.
    pi_hat, stderr : (n,) arrays
        Estimated ratio and its standard error at ``omega``.
    ts : float
        Sample time, time unit.
    tol : Tolerances
        Verdict tolerances and confidence level.
    omega_min : float, optional
        Lowest frequency the data resolve (default ``omega.min()``): a model pole well below
        it makes the channel integrating for the purposes of the verdicts.
    """
    ok = np.isfinite(pi_hat) & np.isfinite(stderr) & (stderr > 0)
    omega, pi_hat, stderr = omega[ok], pi_hat[ok], stderr[ok]
    w_low = float(omega.min()) if omega_min is None and omega.size else (omega_min or 0.0)
    integrating = element.alpha < tol.pole * w_low
    if omega.size < 4:
        return inconclusive_fit(integrating, "fewer than 4 coherent frequencies")
    wts = 1.0 / stderr
    theta_m = element.theta

    # 1. delay by grid search with α_p = α (ρ by linear least squares at each point), then
    #    a bounded 1-D refinement around the best few grid points: with precise data the
    #    cost is very narrow in Δθ and has kinks at whole-sample delays.
    b = pi_hat * wts

    ratio = _RatioModel(element, omega, ts)

    def delay_cost(dth: float) -> tuple[float, float]:
        a = ratio(1.0, element.alpha, dth) * wts
        rho = float(np.real(np.vdot(a, b)) / np.real(np.vdot(a, a)))
        return float(np.sum(np.abs(b - rho * a) ** 2)), rho

    step = ts / 4
    grid = np.arange(-theta_m, theta_m + 20 * ts + step / 2, step)
    costs = np.array([delay_cost(d)[0] for d in grid])
    starts = []
    for k in np.argsort(costs)[:3]:
        lo_d, hi_d = max(grid[k] - step, -theta_m), grid[k] + step
        r = optimize.minimize_scalar(
            lambda d: delay_cost(d)[0],
            bounds=(lo_d, hi_d),
            method="bounded",
            options={"xatol": 1e-4 * ts},
        )
        starts.append((float(r.x), delay_cost(float(r.x))[1]))

    # 2. refine all three parameters from each start (and a few starts on the pole)
    scale_a = max(element.alpha, w_low, 1e-3)

    def resid(p: np.ndarray) -> np.ndarray:
        r = (pi_hat - ratio(p[0], p[1] * scale_a, p[2] * ts)) * wts
        return np.concatenate([r.real, r.imag])

    lower = np.array([-np.inf, 0.0, -theta_m / ts])
    sol = None
    factors = (1.0,) if integrating else (1.0, 0.8, 1.25)
    # the best start first; the others only when its residuals exceed their errors
    for n_try, (dth0, rho0, factor) in enumerate((d, r, f) for d, r in starts for f in factors):
        x0 = np.array([rho0, factor * element.alpha / scale_a, dth0 / ts])
        x0 = np.maximum(x0, lower + 1e-12)
        trial = optimize.least_squares(
            resid, x0, bounds=(lower, np.inf), x_scale="jac", method="trf"
        )
        if sol is None or trial.cost < sol.cost:
            sol = trial
        if n_try == 0 and 2 * sol.cost / max(sol.fun.size - 3, 1) < 1.5:
            break
    J = sol.jac
    n_res = J.shape[0]
    dof = max(n_res - 3, 1)
    chi2 = float(np.sum(sol.fun**2)) / dof
    try:
        cov_s = np.linalg.inv(J.T @ J) * max(chi2, 1.0)
    except np.linalg.LinAlgError:
        cov_s = np.linalg.pinv(J.T @ J) * max(chi2, 1.0)
    D = np.diag([1.0, scale_a, ts])
    cov = D @ cov_s @ D
    rho, alpha_p, dtheta = sol.x[0], sol.x[1] * scale_a, sol.x[2] * ts
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    z = tol.z

    weak = ""
    if not sd[0] <= tol.max_relative_error * abs(rho):
        weak = f"k_p/k_m = {rho:.3g} ± {sd[0]:.2g}"
    # gain: static-gain ratio (integrator-gain ratio for an integrating channel)
    if integrating:
        g, g_sd = rho, sd[0]
    else:
        if rho != 0 and alpha_p > 0:
            g = rho * element.alpha / alpha_p
            # delta method on log|K_p/K_m| = log|ρ| + log α − log α_p
            var_log = cov[0, 0] / rho**2 + cov[1, 1] / alpha_p**2 - 2 * cov[0, 1] / (rho * alpha_p)
            g_sd = abs(g) * math.sqrt(max(var_log, 0.0))
        else:
            g, g_sd = math.inf, math.inf
    if not weak and not g_sd <= tol.max_relative_error * abs(g):
        weak = f"K_p/K_m = {g:.3g} ± {g_sd:.2g}"
    g_ci = (g - z * g_sd, g + z * g_sd)
    if g_ci[1] < 0:
        gv = "inverted"
    else:
        gv = _interval_verdict(*g_ci, 1.0, tol.gain, "higher", "lower")
    gain = Verdict(gv, g, g_ci)

    # dynamics: τ_p/τ_m = α/α_p; for an integrating channel, a resolvable plant pole
    if integrating:
        a_sd = sd[1]
        a_ci = (max(alpha_p - z * a_sd, 0.0), alpha_p + z * a_sd)
        limit = tol.pole * w_low
        if a_ci[1] <= limit:
            dv = "none"
        elif a_ci[0] > limit:
            dv = "faster"
        else:
            dv = "inconclusive"
        dynamics = Verdict(dv, alpha_p, a_ci)
    else:
        t_ratio = element.alpha / alpha_p if alpha_p > 0 else math.inf
        t_sd = t_ratio * sd[1] / alpha_p if alpha_p > 0 else math.inf
        t_ci = (t_ratio - z * t_sd, t_ratio + z * t_sd)
        dynamics = Verdict(
            _interval_verdict(*t_ci, 1.0, tol.time_constant, "slower", "faster"), t_ratio, t_ci
        )

    d_ci = (dtheta - z * sd[2], dtheta + z * sd[2])
    delay = Verdict(
        _interval_verdict(*d_ci, 0.0, tol.delay_samples * ts, "longer", "shorter"), dtheta, d_ci
    )
    verdicts = (gain.verdict, dynamics.verdict, delay.verdict)
    if any(v not in ("none", "inconclusive") for v in verdicts):
        mismatch = "yes"
    elif all(v == "none" for v in verdicts):
        mismatch = "no"
    else:
        mismatch = "inconclusive"
    fit = ChannelFit(
        integrating=integrating,
        rho=float(rho),
        alpha_p=float(alpha_p),
        dtheta=float(dtheta),
        cov=cov,
        chi2_dof=chi2,
        n_points=int(omega.size),
        gain=gain,
        dynamics=dynamics,
        delay=delay,
        mismatch=mismatch,
    )
    if weak:
        # too weakly excited to diagnose: keep the estimates, withhold the verdicts
        return withhold(
            fit,
            f"weak excitation: {weak} (relative standard error above "
            f"{tol.max_relative_error:.0%})",
        )
    return fit
