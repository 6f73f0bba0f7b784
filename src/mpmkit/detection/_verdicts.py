"""The verdicts of paper Table 2 (SPEC §8), one set of rules for every estimator.

A parameter's verdict is a test of its confidence interval against a practical tolerance:
a direction only when the whole interval lies beyond the tolerance, ``none`` only when it
lies within, otherwise ``inconclusive``. Ratios are plant over model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy import optimize, stats

from mpmkit._json import finite

__all__ = [
    "ChannelFit",
    "Tolerances",
    "Verdict",
    "channel_verdicts",
    "delay_verdict",
    "gain_verdict",
    "hold_delay",
    "hold_part",
    "hold_weak_delay",
    "inconclusive_fit",
    "interval_verdict",
    "mismatch_of",
    "pole_limit",
    "pole_verdict",
    "strict_interval",
    "time_constant_verdict",
    "time_to_decide",
    "weak_gain",
    "withhold",
]


@dataclass(frozen=True)
class Tolerances:
    """Practical tolerances of the verdicts (SPEC §8).

    Parameters
    ----------
    gain : float
        Relative tolerance on the static-gain (integrator-gain) ratio: 0.05 is ±5 %.
    time_constant : float
        Relative tolerance on the time-constant ratio τ_p/τ_m.
    delay_samples : float
        Tolerance on θ_p − θ_m, in samples.
    pole : float
        A model channel whose pole lies below ``pole`` × the lowest frequency the record
        resolves is integrating for the purposes of the verdicts.
    horizon_samples : int or None
        For integrating channels the plant pole α_p is ``none`` when its effect on the step
        response over this many samples (the MPC's prediction horizon, paper eq. 1:
        N_P = 20) stays within the gain tolerance: 1 − (1 − e^{−α T})/(α T) ≤ ``gain``.
        None (default): the MPC's own horizon when the record names its tuning, else 20.
    confidence : float
        Two-sided confidence level of every interval, and of the ``none`` test.
    direction_confidence : float
        Level of the interval a direction (``higher``, ``slower``, ``longer``, …) must
        clear. Higher than ``confidence``: a wrong direction sends an engineer to
        re-identify the wrong sub-model, an ``inconclusive`` only asks for more data.
        0.998 is a 5 % family-wise error over the 27 parameters of a 3 × 3 diagnosis
        (Bonferroni).
    max_relative_error : float
        A gain or time-constant ratio whose relative standard error is above this is too
        weakly excited for its linearised interval to be trusted: that parameter alone is
        ``inconclusive``.
    """

    gain: float = 0.05
    time_constant: float = 0.05
    delay_samples: float = 0.3
    pole: float = 0.1
    horizon_samples: int | None = None
    confidence: float = 0.95
    direction_confidence: float = 0.998
    max_relative_error: float = 0.2

    def __post_init__(self) -> None:
        from mpmkit.errors import SettingsError
        from mpmkit.limits import MAX_CONFIDENCE

        for name in ("gain", "time_constant", "delay_samples", "pole", "max_relative_error"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise SettingsError(
                    f"tolerance {name}={v!r} must be a finite number > 0", parameter=name
                )
        if not (0.5 <= self.confidence <= MAX_CONFIDENCE):
            raise SettingsError(
                f"confidence={self.confidence!r} must be in [0.5, {MAX_CONFIDENCE}]",
                parameter="confidence",
            )
        if not (self.confidence <= self.direction_confidence <= MAX_CONFIDENCE):
            raise SettingsError(
                f"direction_confidence={self.direction_confidence!r} must be in "
                f"[confidence, {MAX_CONFIDENCE}]",
                parameter="direction_confidence",
            )
        h = self.horizon_samples
        if h is not None and not (isinstance(h, int) and h >= 1):
            raise SettingsError(
                f"horizon_samples={self.horizon_samples!r} must be an integer >= 1",
                parameter="horizon_samples",
            )

    @property
    def z(self) -> float:
        """Two-sided normal quantile of the confidence level."""
        return float(stats.norm.ppf(0.5 + self.confidence / 2))

    @property
    def z_direction(self) -> float:
        """Two-sided normal quantile of the direction confidence level."""
        return float(stats.norm.ppf(0.5 + self.direction_confidence / 2))


@dataclass(frozen=True)
class Verdict:
    """One parameter's verdict, estimate and confidence interval.

    ``record_needed`` is, for an ``inconclusive`` verdict, the record length (model time
    unit) of the same excitation after which the interval would clear its tolerance,
    assuming the half-width shrinks as 1/√T; NaN when it cannot be said.
    """

    verdict: str
    estimate: float
    ci: tuple[float, float]
    record_needed: float = math.nan

    def to_dict(self, name: str) -> dict:
        d = {"verdict": self.verdict, name: finite(self.estimate)}
        d["ci"] = [finite(self.ci[0]), finite(self.ci[1])]
        if self.verdict == "inconclusive" and math.isfinite(self.record_needed):
            d["record_needed"] = float(self.record_needed)
        return d

    def held(self) -> Verdict:
        """The same estimate and interval, verdict withheld."""
        return replace(self, verdict="inconclusive")


def interval_verdict(
    lo: float,
    hi: float,
    center: float,
    tol: float,
    above: str,
    below: str,
    strict: tuple[float, float] | None = None,
) -> str:
    """``none`` when [lo, hi] lies within center ± tol; ``above``/``below`` when the
    ``strict`` interval (default [lo, hi]) lies beyond it; else ``inconclusive``. A
    direction needs only its near end finite: a profile interval may stay open on the
    far side (a pole at its bound), and [1.3, ∞) still lies beyond the tolerance."""
    if math.isnan(lo) or math.isnan(hi):
        return "inconclusive"
    s_lo, s_hi = strict if strict is not None else (lo, hi)
    if math.isfinite(s_lo) and s_lo > center + tol and lo > center + tol:
        return above
    if math.isfinite(s_hi) and s_hi < center - tol and hi < center - tol:
        return below
    if math.isfinite(lo) and math.isfinite(hi) and lo >= center - tol and hi <= center + tol:
        return "none"
    return "inconclusive"


def strict_interval(
    estimate: float, ci: tuple[float, float], tol: Tolerances, bounds=(-math.inf, math.inf)
) -> tuple[float, float]:
    """The interval at ``direction_confidence``: each side of ``ci`` widened about the
    estimate by z_direction / z (exact for a Wald interval and for a quadratic profile),
    kept within the parameter's ``bounds``."""
    k = tol.z_direction / tol.z
    lo, hi = ci
    return (
        max(estimate - k * (estimate - lo), bounds[0]),
        min(estimate + k * (hi - estimate), bounds[1]),
    )


def gain_verdict(
    g: float, lo: float, hi: float, tol: Tolerances, strict: tuple[float, float] | None = None
) -> str:
    """Static-gain ratio: ``inverted`` when the whole strict interval is negative; no
    ``lower`` while the strict interval reaches zero (the sign is then not established).
    ``strict``: the interval at the direction level (a profile-likelihood one; default
    [lo, hi] widened by `strict_interval`)."""
    if strict is None:
        strict = strict_interval(g, (lo, hi), tol)
    if math.isfinite(strict[1]) and strict[1] < 0:
        return "inverted"
    verdict = interval_verdict(lo, hi, 1.0, tol.gain, "higher", "lower", strict)
    if verdict == "lower" and strict[0] <= 0:
        return "inconclusive"
    return verdict


def time_constant_verdict(
    t: float, lo: float, hi: float, tol: Tolerances, strict: tuple[float, float] | None = None
) -> str:
    """τ_p/τ_m: ``slower`` above the tolerance, ``faster`` below (log-normal interval, or
    a profile-likelihood one with its own ``strict`` interval at the direction level)."""
    if strict is not None:
        return interval_verdict(lo, hi, 1.0, tol.time_constant, "slower", "faster", strict)
    if not (t > 0 and lo > 0 and math.isfinite(hi)):
        return interval_verdict(lo, hi, 1.0, tol.time_constant, "slower", "faster")
    logs = strict_interval(math.log(t), (math.log(lo), math.log(hi)), tol)
    strict = (math.exp(logs[0]), math.exp(logs[1]))
    return interval_verdict(lo, hi, 1.0, tol.time_constant, "slower", "faster", strict)


def delay_verdict(
    d: float,
    lo: float,
    hi: float,
    ts: float,
    tol: Tolerances,
    bound: float = -math.inf,
    strict: tuple[float, float] | None = None,
) -> str:
    """θ_p − θ_m in the model's time unit against ± ``delay_samples`` samples; ``bound``
    is the lowest possible value (θ_p ≥ 0); ``strict`` the interval at the direction level
    (a profile-likelihood one; default [lo, hi] widened by `strict_interval`)."""
    if strict is None:
        strict = strict_interval(d, (lo, hi), tol, (bound, math.inf))
    return interval_verdict(lo, hi, 0.0, tol.delay_samples * ts, "longer", "shorter", strict)


def pole_limit(ts: float, tol: Tolerances) -> float:
    """Largest plant pole (1/time unit) of an integrating channel that is still ``none``.

    Over the horizon T = ``horizon_samples`` × ts the step response of k/(s + α) falls
    short of the integrator's k·t by 1 − (1 − e^{−αT})/(αT); the limit is the α at which
    that equals the gain tolerance.
    """
    target = tol.gain

    def short(x: float) -> float:
        return 1.0 + math.expm1(-x) / x - target

    x = optimize.brentq(short, 1e-9, 50.0)
    return x / ((tol.horizon_samples or 20) * ts)  # None: the paper's N_P = 20


def pole_verdict(a: float, lo: float, hi: float, ts: float, tol: Tolerances) -> str:
    """Integrating channel: ``faster`` when the plant has a pole that matters (strict
    interval beyond the limit), ``none`` when the interval stays below it."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "inconclusive"
    limit = pole_limit(ts, tol)
    if hi <= limit:
        return "none"
    if strict_interval(a, (lo, hi), tol, (0.0, math.inf))[0] > limit:
        return "faster"
    return "inconclusive"


def mismatch_of(*verdicts: str) -> str:
    """``yes`` when any parameter shows a direction, ``no`` when all are ``none``."""
    if any(v not in ("none", "inconclusive") for v in verdicts):
        return "yes"
    if all(v == "none" for v in verdicts):
        return "no"
    return "inconclusive"


def time_to_decide(
    estimate: float,
    ci: tuple[float, float],
    edges: tuple[float, ...],
    length: float,
    direction_factor: float = 1.0,
) -> float:
    """Record length at which an interval like this one would clear the tolerance.

    The half-width of each side of the interval shrinks as 1/√T. An estimate inside the
    tolerance band needs both sides inside it (``none``); one beyond an edge needs the side
    facing that edge to clear it (a direction).

    Parameters
    ----------
    estimate : float
        The current estimate.
    ci : (float, float)
        Its interval (possibly asymmetric: a profile interval, or one closed by a bound).
    edges : tuple of float
        The tolerance edges (for example 0.95 and 1.05 of a ratio).
    length : float
        The length of the record that gave ``ci`` (model time unit).
    direction_factor : float
        z_direction / z: a direction must clear the tolerance at the direction level, so
        the half-width facing the edge counts this many times.

    Returns
    -------
    float
        The length needed; NaN when the estimate sits on an edge or nothing is finite.
    """
    lo, hi = ci
    if not all(math.isfinite(v) for v in (estimate, lo, hi, length)):
        return math.nan
    lower, upper = min(edges), max(edges)

    def factor(edge: float) -> float:
        gap = abs(edge - estimate)
        side = (hi - estimate) if edge > estimate else (estimate - lo)
        return math.inf if gap <= 1e-12 * max(abs(edge), 1.0) else (max(side, 0.0) / gap) ** 2

    if lower <= estimate <= upper:
        f = max(factor(lower), factor(upper)) if len(edges) > 1 else factor(upper)
    else:
        f = factor(lower if estimate < lower else upper) * direction_factor**2
    return length * f if math.isfinite(f) else math.nan


@dataclass(frozen=True)
class ChannelFit:
    """Fitted ratio parameters of one channel and its Table 2 verdicts.

    ``rho`` = k_p/k_m (high-frequency gain ratio), ``alpha_p`` the plant pole (1/time unit),
    ``dtheta`` = θ_p − θ_m (time unit), with their covariance ``cov`` (in that order).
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

    def predict(self, element, omega: np.ndarray, ts: float) -> np.ndarray:
        """Π(ω) of the fitted parameters against ``element`` (paper eq. 11)."""
        from mpmkit.detection._fit import ratio_response

        return ratio_response(
            element, omega, ts, self.rho, self.alpha_p, self.dtheta, self.integrating
        )


def inconclusive_fit(integrating: bool, reason: str) -> ChannelFit:
    """A channel the data cannot diagnose at all (an MV that never moves, no band)."""
    nan = float("nan")
    v = Verdict("inconclusive", nan, (nan, nan))
    return ChannelFit(
        integrating, nan, nan, nan, np.full((3, 3), nan), nan, 0, v, v, v, "inconclusive", reason
    )


def weak_gain(fit: ChannelFit, tol: Tolerances) -> bool:
    """Whether the channel's gain ratio is known to worse than ``tol.max_relative_error``."""
    lo, hi = fit.gain.ci
    g_sd = (hi - lo) / (2 * tol.z) if math.isfinite(hi - lo) else math.inf
    return not g_sd <= tol.max_relative_error * abs(fit.gain.estimate)


def hold_part(fit: ChannelFit, part: str, why: str) -> ChannelFit:
    """The same fit with the direction of ``part`` (``gain``, ``dynamics`` or ``delay``)
    withheld (``inconclusive``), the mismatch word read again, and the reason."""
    v = getattr(fit, part)
    if v.verdict in ("none", "inconclusive"):
        return fit
    fit = replace(fit, **{part: v.held()})
    return replace(
        fit,
        mismatch=mismatch_of(fit.gain.verdict, fit.dynamics.verdict, fit.delay.verdict),
        reason="; ".join(r for r in (fit.reason, f"{part} direction withheld: {why}") if r),
    )


def hold_delay(fit: ChannelFit, why: str) -> ChannelFit:
    """The same fit with its delay direction withheld (``inconclusive``) and the reason."""
    return hold_part(fit, "delay", why)


def hold_weak_delay(fit: ChannelFit, tol: Tolerances) -> ChannelFit:
    """A delay direction needs a channel whose gain ratio is known within the gate: where
    it is not, the delay is read off a response buried in noise, and its interval can sit
    on a local minimum (a SLEV/MFO delay 'longer' at 10–14 samples against a truth of 0,
    once in 20 noisy days of designed excitation, whose bound's SD is 10 samples)."""
    if weak_gain(fit, tol):
        return hold_delay(fit, "ratio too weakly estimated")
    return fit


def withhold(fit: ChannelFit, reason: str) -> ChannelFit:
    """The same fit with every verdict ``inconclusive`` (estimates kept) and a reason.

    No record length is promised: what withholds a whole channel (a fit that does not
    explain the data, a plant changing within the record, a missing channel, the noise
    model) is not cured by more of the same data."""

    def held(v: Verdict) -> Verdict:
        return replace(v.held(), record_needed=math.nan)

    return replace(
        fit,
        gain=held(fit.gain),
        dynamics=held(fit.dynamics),
        delay=held(fit.delay),
        mismatch="inconclusive",
        reason="; ".join(r for r in (fit.reason, reason) if r),
    )


def _needed(
    v: Verdict,
    edges: tuple[float, ...],
    length: float,
    rel_se: float = 0.0,
    gate: float = 1.0,
    direction_factor: float = 1.0,
) -> Verdict:
    """Attach the record length that would decide an ``inconclusive`` verdict.

    Both conditions must come true: the interval clears the tolerance, and a gated ratio's
    relative standard error ``rel_se`` falls to the gate (both shrink as 1/√T).
    """
    if v.verdict != "inconclusive":
        return v
    need = time_to_decide(v.estimate, v.ci, edges, length, direction_factor)
    if rel_se > gate and math.isfinite(need):
        need = max(need, length * (rel_se / gate) ** 2)
    if need <= length:
        # the interval clears already and another rule holds the verdict (a gain's sign
        # not established): a longer record is not what it takes
        need = math.nan
    return replace(v, record_needed=need)


def static_gain_ratio(
    alpha_m: float, rho: float, alpha_p: float, cov: np.ndarray
) -> tuple[float, float]:
    """K_p/K_m = ρ α_m/α_p and its standard error by the delta method on
    log|K_p/K_m| = log|ρ| + log α_m − log α_p (``cov`` of (ρ, α_p, …))."""
    if rho == 0 or alpha_p <= 0:
        return math.inf, math.inf
    g = rho * alpha_m / alpha_p
    var_log = cov[0, 0] / rho**2 + cov[1, 1] / alpha_p**2 - 2 * cov[0, 1] / (rho * alpha_p)
    return g, abs(g) * math.sqrt(max(var_log, 0.0))


def _gain(
    element,
    rho,
    alpha_p,
    cov,
    sd,
    tol: Tolerances,
    integrating: bool,
    length: float,
    profile=None,
):
    """K_p/K_m = ρ α/α_p (the integrator-gain ratio ρ when integrating), delta method; or
    the ``profile`` (interval, interval at the direction level) where the fit gave one."""
    z = tol.z
    if integrating:
        g, g_sd = rho, sd[0]
    else:
        g, g_sd = static_gain_ratio(element.alpha, rho, alpha_p, cov)
    g_rel = g_sd / abs(g) if g != 0 else math.inf
    k = tol.z_direction / tol.z
    edges = (1 - tol.gain, 1 + tol.gain)
    if profile:
        g_ci, strict = profile
        gain = Verdict(gain_verdict(g, *g_ci, tol, strict), g, tuple(g_ci))
        return _needed(gain, edges, length, 0.0, 1.0, k)
    g_ci = (g - z * g_sd, g + z * g_sd)
    gain = Verdict(gain_verdict(g, *g_ci, tol), g, g_ci)
    if not g_rel <= tol.max_relative_error:
        gain = gain.held()
    return _needed(gain, edges, length, g_rel, tol.max_relative_error, k)


def _dynamics(
    element,
    alpha_p,
    sd,
    ts,
    tol: Tolerances,
    integrating: bool,
    length: float,
    profile=None,
):
    """τ_p/τ_m = α/α_p on a log-normal interval (or the ``profile`` intervals where the fit
    gave them), or the plant pole of an integrator."""
    z, k = tol.z, tol.z_direction / tol.z
    if integrating:
        a_ci = (max(alpha_p - z * sd[1], 0.0), alpha_p + z * sd[1])
        dynamics = Verdict(pole_verdict(alpha_p, *a_ci, ts, tol), alpha_p, a_ci)
        return _needed(dynamics, (0.0, pole_limit(ts, tol)), length, 0.0, 1.0, k)
    t_ratio = element.alpha / alpha_p if alpha_p > 0 else math.inf
    edges = (1 - tol.time_constant, 1 + tol.time_constant)
    if profile:
        t_ci, strict = profile
        dynamics = Verdict(
            time_constant_verdict(t_ratio, *t_ci, tol, strict), t_ratio, tuple(t_ci)
        )
        return _needed(dynamics, edges, length, 0.0, 1.0, k)
    r = sd[1] / alpha_p if alpha_p > 0 else math.inf
    t_ci = (t_ratio * math.exp(-z * r), t_ratio * math.exp(z * r)) if r < 50 else (0, math.inf)
    dynamics = Verdict(time_constant_verdict(t_ratio, *t_ci, tol), t_ratio, t_ci)
    if not r <= tol.max_relative_error:
        dynamics = dynamics.held()
    return _needed(dynamics, edges, length, r, tol.max_relative_error, k)


def channel_verdicts(
    element,
    rho: float,
    alpha_p: float,
    dtheta: float,
    cov: np.ndarray,
    ts: float,
    tol: Tolerances,
    integrating: bool,
    delay_ci: tuple[float, float] | None = None,
    length: float = math.nan,
    chi2_dof: float = math.nan,
    n_points: int = 0,
    delay_ci_direction: tuple[float, float] | None = None,
    gain_profile: tuple | None = None,
    dynamics_profile: tuple | None = None,
) -> ChannelFit:
    """Table 2 verdicts of one channel from its fitted (ρ, α_p, Δθ) and their covariance.

    Each parameter is judged on its own (paper Table 2): a gain or time-constant ratio
    whose relative standard error exceeds ``tol.max_relative_error`` is ``inconclusive``
    without withholding the others.

    Parameters
    ----------
    element : Element
        The model's element (α and θ of the model).
    rho, alpha_p, dtheta : float
        k_p/k_m, the plant pole and θ_p − θ_m.
    cov : (3, 3) array
        Their covariance.
    ts : float
        Sample time (the delay tolerance is in samples).
    tol : Tolerances
    integrating : bool
        Judge the gain as an integrator-gain ratio and the pole by `pole_verdict`.
    delay_ci : (float, float), optional
        An interval of Δθ (a profile-likelihood one); default the Wald interval.
    delay_ci_direction : (float, float), optional
        The interval of Δθ at ``tol.direction_confidence`` a direction must clear; default
        ``delay_ci`` widened by `strict_interval`.
    length : float
        Record length (model time unit), for the time each undecided verdict needs.
    gain_profile, dynamics_profile : ((float, float), (float, float)), optional
        Profile-likelihood intervals of K_p/K_m and τ_p/τ_m, at ``tol.confidence`` and at
        ``tol.direction_confidence``. Given, they replace the delta-method interval and
        the ``max_relative_error`` gate (which exists because that interval under-covers
        on weakly excited channels).
    """
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    gain = _gain(element, rho, alpha_p, cov, sd, tol, integrating, length, gain_profile)
    dynamics = _dynamics(element, alpha_p, sd, ts, tol, integrating, length, dynamics_profile)
    z = tol.z
    d_ci = delay_ci if delay_ci is not None else (dtheta - z * sd[2], dtheta + z * sd[2])
    delay = Verdict(
        delay_verdict(dtheta, *d_ci, ts, tol, -element.theta, delay_ci_direction),
        dtheta,
        tuple(d_ci),
    )
    edges = (-tol.delay_samples * ts, tol.delay_samples * ts)
    delay = _needed(delay, edges, length, 0.0, 1.0, tol.z_direction / tol.z)
    return ChannelFit(
        integrating=integrating,
        rho=float(rho),
        alpha_p=float(alpha_p),
        dtheta=float(dtheta),
        cov=cov,
        chi2_dof=float(chi2_dof),
        n_points=int(n_points),
        gain=gain,
        dynamics=dynamics,
        delay=delay,
        mismatch=mismatch_of(gain.verdict, dynamics.verdict, delay.verdict),
    )
