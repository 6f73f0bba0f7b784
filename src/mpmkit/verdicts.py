"""The verdict vocabulary and its interval rules, one set for every estimator (paper Table 2).

A parameter's verdict is a test of its confidence interval against a practical tolerance:
a direction only when the whole interval lies beyond the tolerance, ``none`` only when it
lies within, otherwise ``inconclusive``. Ratios are plant over model.

This module sits below `mpmkit.detection` and `mpmkit.simulation`: the diagnosis judges
its estimates by these rules, and a scenario's truth labels are the same rules applied to
the exact change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Final, Literal

from scipy import optimize

from mpmkit._json import finite
from mpmkit._tolerances import ChannelBands, Tolerances, normal_quantile

__all__ = [
    "FASTER",
    "HARMLESS",
    "HIGHER",
    "INCONCLUSIVE",
    "INVERTED",
    "LONGER",
    "LOWER",
    "MATTERS",
    "NO",
    "NONE",
    "SHORTER",
    "SLOWER",
    "UNDECIDED",
    "YES",
    "ChannelBands",
    "DelayWord",
    "DynamicsWord",
    "GainWord",
    "MismatchWord",
    "ParameterWord",
    "RelevanceWord",
    "Tolerances",
    "Verdict",
    "delay_verdict",
    "gain_verdict",
    "interval_verdict",
    "mismatch_of",
    "normal_quantile",
    "pole_limit",
    "pole_verdict",
    "static_gain_ratio",
    "strict_interval",
    "time_constant_verdict",
    "time_to_decide",
]

#: No parameter can be judged either way from these data.
INCONCLUSIVE: Final = "inconclusive"
#: The interval lies within the tolerance: no mismatch in this parameter.
NONE: Final = "none"
#: Gain ratio above (``HIGHER``) or below (``LOWER``) the tolerance, or negative.
HIGHER: Final = "higher"
LOWER: Final = "lower"
INVERTED: Final = "inverted"
#: Time-constant ratio below (``FASTER``) or above (``SLOWER``) the tolerance.
FASTER: Final = "faster"
SLOWER: Final = "slower"
#: Delay difference above (``LONGER``) or below (``SHORTER``) the tolerance.
LONGER: Final = "longer"
SHORTER: Final = "shorter"
#: A channel's mismatch: some parameter shows a direction, all are ``none``.
YES: Final = "yes"
NO: Final = "no"
#: A channel's mismatch against the controller: its cost's interval lies beyond the chosen
#: performance loss (``MATTERS``) or within it (``HARMLESS``).
MATTERS: Final = "matters"
HARMLESS: Final = "harmless"
#: The words that name no direction.
UNDECIDED: Final = (NONE, INCONCLUSIVE)

GainWord = Literal["higher", "lower", "inverted", "none", "inconclusive"]
DynamicsWord = Literal["faster", "slower", "none", "inconclusive"]
DelayWord = Literal["longer", "shorter", "none", "inconclusive"]
ParameterWord = GainWord | DynamicsWord | DelayWord
MismatchWord = Literal["yes", "no", "inconclusive"]
RelevanceWord = Literal["matters", "harmless", "inconclusive"]


@dataclass(frozen=True)
class Verdict:
    """One parameter's verdict, estimate and confidence interval.

    ``record_needed`` is, for an ``inconclusive`` verdict, the record length (model time
    unit) of the same excitation after which the interval would clear its tolerance,
    assuming the half-width shrinks as 1/√T; NaN when it cannot be said.

    Examples
    --------
    >>> v = Verdict(HIGHER, 1.3, (1.2, 1.4))
    >>> v.held().verdict
    'inconclusive'
    >>> v.to_dict("ratio")
    {'verdict': 'higher', 'ratio': 1.3, 'ci': [1.2, 1.4]}
    """

    verdict: str
    estimate: float
    ci: tuple[float, float]
    record_needed: float = math.nan

    def to_dict(self, name: str) -> dict:
        """The verdict, the estimate under ``name`` and the interval, NaN as None.

        Returns
        -------
        dict
            ``verdict``, ``name``, ``ci`` and, for an ``inconclusive`` verdict with a
            finite one, ``record_needed``.
        """

        d = {"verdict": self.verdict, name: finite(self.estimate)}
        d["ci"] = [finite(self.ci[0]), finite(self.ci[1])]
        if self.verdict == INCONCLUSIVE and math.isfinite(self.record_needed):
            d["record_needed"] = float(self.record_needed)
        return d

    def held(self) -> Verdict:
        """The same estimate and interval, verdict withheld.

        Returns
        -------
        Verdict
            A copy whose verdict is ``inconclusive``.
        """
        return replace(self, verdict=INCONCLUSIVE)


def interval_verdict(
    lo: float,
    hi: float,
    center: float,
    tol: float,
    above: str,
    below: str,
    strict: tuple[float, float] | None = None,
    edges: tuple[float, float] | None = None,
) -> str:
    """The word of an interval against a tolerance band about ``center`` (or the band
    ``edges``, lower and upper, where given).

    ``none`` when [lo, hi] lies within center ± tol; ``above``/``below`` when the
    ``strict`` interval (default [lo, hi]) lies beyond it; else ``inconclusive``. A
    direction needs only its near end finite: a profile interval may stay open on the
    far side (a pole at its bound), and [1.3, ∞) still lies beyond the tolerance.

    Returns
    -------
    str
        ``above``, ``below``, ``none`` or ``inconclusive``.

    Examples
    --------
    >>> interval_verdict(1.2, 1.4, 1.0, 0.05, HIGHER, LOWER)
    'higher'
    >>> interval_verdict(0.98, 1.02, 1.0, 0.05, HIGHER, LOWER)
    'none'
    >>> interval_verdict(0.9, 1.2, 1.0, 0.05, HIGHER, LOWER)
    'inconclusive'
    """
    if math.isnan(lo) or math.isnan(hi):
        return INCONCLUSIVE
    e_lo, e_hi = edges if edges is not None else (center - tol, center + tol)
    s_lo, s_hi = strict if strict is not None else (lo, hi)
    if math.isfinite(s_lo) and s_lo > e_hi and lo > e_hi:
        return above
    if math.isfinite(s_hi) and s_hi < e_lo and hi < e_lo:
        return below
    if math.isfinite(lo) and math.isfinite(hi) and lo >= e_lo and hi <= e_hi:
        return NONE
    return INCONCLUSIVE


def strict_interval(
    estimate: float, ci: tuple[float, float], tol: Tolerances, bounds=(-math.inf, math.inf)
) -> tuple[float, float]:
    """The interval at ``direction_confidence``.

    Each side of ``ci`` is widened about the estimate by z_direction / z (exact for a Wald
    interval and for a quadratic profile) and kept within the parameter's ``bounds``.

    Returns
    -------
    (float, float)
        The widened interval.

    Examples
    --------
    >>> lo, hi = strict_interval(1.0, (0.9, 1.1), Tolerances(), bounds=(0.95, 2.0))
    >>> lo, round(hi, 4)
    (0.95, 1.1577)
    """
    k = tol.z_direction / tol.z
    lo, hi = ci
    return (
        max(estimate - k * (estimate - lo), bounds[0]),
        min(estimate + k * (hi - estimate), bounds[1]),
    )


def gain_verdict(
    g: float, lo: float, hi: float, tol: Tolerances, strict: tuple[float, float] | None = None
) -> str:
    """The word of a static-gain ratio K_p/K_m.

    ``inverted`` when the whole strict interval is negative; no ``lower`` while the strict
    interval reaches zero (the sign is then not established). ``strict``: the interval at
    the direction level (a profile-likelihood one; default [lo, hi] widened by
    `strict_interval`).

    Returns
    -------
    str
        ``higher``, ``lower``, ``inverted``, ``none`` or ``inconclusive``.

    Examples
    --------
    >>> gain_verdict(1.5, 1.4, 1.6, Tolerances())
    'higher'
    >>> gain_verdict(-1.0, -1.1, -0.9, Tolerances())
    'inverted'
    """
    if strict is None:
        strict = strict_interval(g, (lo, hi), tol)
    if math.isfinite(strict[1]) and strict[1] < 0:
        return INVERTED
    verdict = interval_verdict(lo, hi, 1.0, tol.gain, HIGHER, LOWER, strict, tol.gain_edges)
    if verdict == LOWER and strict[0] <= 0:
        return INCONCLUSIVE
    return verdict


def time_constant_verdict(
    t: float, lo: float, hi: float, tol: Tolerances, strict: tuple[float, float] | None = None
) -> str:
    """The word of a time-constant ratio τ_p/τ_m: ``slower`` above the tolerance,
    ``faster`` below (log-normal interval, or a profile-likelihood one with its own
    ``strict`` interval at the direction level).

    Returns
    -------
    str
        ``slower``, ``faster``, ``none`` or ``inconclusive``.

    Examples
    --------
    >>> time_constant_verdict(0.5, 0.45, 0.55, Tolerances())
    'faster'
    """
    if strict is not None:
        return interval_verdict(
            lo, hi, 1.0, tol.time_constant, SLOWER, FASTER, strict, tol.time_constant_edges
        )
    if not (t > 0 and lo > 0 and math.isfinite(hi)):
        return interval_verdict(
            lo, hi, 1.0, tol.time_constant, SLOWER, FASTER, None, tol.time_constant_edges
        )
    logs = strict_interval(math.log(t), (math.log(lo), math.log(hi)), tol)
    strict = (math.exp(logs[0]), math.exp(logs[1]))
    return interval_verdict(
        lo, hi, 1.0, tol.time_constant, SLOWER, FASTER, strict, tol.time_constant_edges
    )


def delay_verdict(
    d: float,
    lo: float,
    hi: float,
    ts: float,
    tol: Tolerances,
    bound: float = -math.inf,
    strict: tuple[float, float] | None = None,
) -> str:
    """The word of θ_p − θ_m in the model's time unit against ± ``delay_samples`` samples.

    ``bound`` is the lowest possible value (θ_p ≥ 0); ``strict`` the interval at the
    direction level (a profile-likelihood one; default [lo, hi] widened by
    `strict_interval`).

    Returns
    -------
    str
        ``longer``, ``shorter``, ``none`` or ``inconclusive``.

    Examples
    --------
    >>> delay_verdict(30.0, 25.0, 35.0, 10.0, Tolerances())
    'longer'
    >>> delay_verdict(0.0, -1.0, 1.0, 10.0, Tolerances())
    'none'
    """
    if strict is None:
        strict = strict_interval(d, (lo, hi), tol, (bound, math.inf))
    return interval_verdict(
        lo, hi, 0.0, tol.delay_samples * ts, LONGER, SHORTER, strict, tol.delay_edges(ts)
    )


def pole_limit(ts: float, tol: Tolerances) -> float:
    """Largest plant pole (1/time unit) of an integrating channel that is still ``none``.

    Over the horizon T = ``horizon_samples`` × ts the step response of k/(s + α) falls
    short of the integrator's k·t by 1 − (1 − e^{−αT})/(αT); the limit is the α at which
    that equals the gain tolerance.

    Returns
    -------
    float
        The limit, 1/time unit.

    Examples
    --------
    >>> round(pole_limit(10.0, Tolerances()), 6)
    0.000517
    """
    if tol.pole_band is not None:
        return tol.pole_band
    target = tol.gain

    def short(x: float) -> float:
        return 1.0 + math.expm1(-x) / x - target

    x = optimize.brentq(short, 1e-9, 50.0)
    return x / ((tol.horizon_samples or 20) * ts)  # None: the paper's N_P = 20


def pole_verdict(a: float, lo: float, hi: float, ts: float, tol: Tolerances) -> str:
    """The word of an integrating channel's plant pole.

    ``faster`` when the plant has a pole that matters (strict interval beyond the limit),
    ``none`` when the interval stays below it.

    Returns
    -------
    str
        ``faster``, ``none`` or ``inconclusive``.

    Examples
    --------
    >>> pole_verdict(0.0, 0.0, 1e-5, 10.0, Tolerances())
    'none'
    """
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return INCONCLUSIVE
    limit = pole_limit(ts, tol)
    if hi <= limit:
        return NONE
    if strict_interval(a, (lo, hi), tol, (0.0, math.inf))[0] > limit:
        return FASTER
    return INCONCLUSIVE


def mismatch_of(*verdicts: str) -> str:
    """A channel's mismatch word from its parameters' words.

    Returns
    -------
    str
        ``yes`` when any parameter shows a direction, ``no`` when all are ``none``, else
        ``inconclusive``.

    Examples
    --------
    >>> mismatch_of(NONE, HIGHER, INCONCLUSIVE), mismatch_of(NONE, NONE)
    ('yes', 'no')
    """
    if any(v not in UNDECIDED for v in verdicts):
        return YES
    if all(v == NONE for v in verdicts):
        return NO
    return INCONCLUSIVE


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

    Examples
    --------
    >>> round(time_to_decide(1.0, (0.9, 1.1), (0.95, 1.05), 100.0), 6)
    400.0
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


def static_gain_ratio(alpha_m: float, rho: float, alpha_p: float, cov) -> tuple[float, float]:
    """K_p/K_m = ρ α_m/α_p and its standard error by the delta method.

    The error is that of log|K_p/K_m| = log|ρ| + log α_m − log α_p, with ``cov`` the
    covariance of (ρ, α_p, …).

    Returns
    -------
    (float, float)
        The ratio and its standard error (both infinite when ρ = 0 or α_p ≤ 0).

    Examples
    --------
    >>> import numpy as np
    >>> static_gain_ratio(1.0, 2.0, 2.0, np.zeros((3, 3)))
    (1.0, 0.0)
    """
    if rho == 0 or alpha_p <= 0:
        return math.inf, math.inf
    g = rho * alpha_m / alpha_p
    var_log = cov[0, 0] / rho**2 + cov[1, 1] / alpha_p**2 - 2 * cov[0, 1] / (rho * alpha_p)
    return g, abs(g) * math.sqrt(max(var_log, 0.0))
