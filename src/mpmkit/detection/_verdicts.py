"""A channel's Table 2 verdicts from its estimate, one set of rules for every estimator.

A parameter's verdict is a test of its confidence interval against a practical tolerance:
a direction only when the whole interval lies beyond the tolerance, ``none`` only when it
lies within, otherwise ``inconclusive``. Ratios are plant over model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from mpmkit.detection._estimate import ChannelEstimate
from mpmkit.detection._ratio import ratio_response
from mpmkit.models import Element
from mpmkit.verdicts import (
    INCONCLUSIVE,
    UNDECIDED,
    Tolerances,
    Verdict,
    delay_verdict,
    gain_verdict,
    interval_verdict,
    mismatch_of,
    pole_limit,
    pole_verdict,
    static_gain_ratio,
    strict_interval,
    time_constant_verdict,
    time_to_decide,
)

__all__ = [
    "ChannelFit",
    "Tolerances",
    "Verdict",
    "delay_verdict",
    "gain_verdict",
    "hold_delay",
    "hold_part",
    "inconclusive_fit",
    "interval_verdict",
    "judge",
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
class ChannelFit:
    """Fitted ratio parameters of one channel and its Table 2 verdicts.

    ``rho`` = k_p/k_m (high-frequency gain ratio), ``alpha_p`` the plant pole (1/time unit),
    ``dtheta`` = θ_p − θ_m (time unit), with their covariance ``cov`` (in that order).

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e = Element(2.0, 0.01, 30.0)
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, Tolerances(), 10.0)
    >>> fit.mismatch, fit.gain.verdict, fit.delay.verdict
    ('yes', 'higher', 'longer')
    >>> bool(np.allclose(fit.predict(e, np.array([1e-4]), 10.0), 1.5, rtol=1e-2))
    True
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
        """Π(ω) of the fitted parameters against ``element`` (paper eq. 11).

        Returns
        -------
        complex array
            The ratio at ``omega``.
        """
        return ratio_response(
            element, omega, ts, self.rho, self.alpha_p, self.dtheta, self.integrating
        )


def inconclusive_fit(integrating: bool, reason: str) -> ChannelFit:
    """A channel the data cannot diagnose at all (an MV that never moves, no band).

    Returns
    -------
    ChannelFit
        NaN parameters, every verdict ``inconclusive``, and the reason.

    Examples
    --------
    >>> inconclusive_fit(False, "MV never moves").mismatch
    'inconclusive'
    """
    nan = float("nan")
    v = Verdict(INCONCLUSIVE, nan, (nan, nan))
    return ChannelFit(
        integrating, nan, nan, nan, np.full((3, 3), nan), nan, 0, v, v, v, INCONCLUSIVE, reason
    )


def weak_gain(fit: ChannelFit, tol: Tolerances) -> bool:
    """Whether the channel's gain ratio is known to worse than ``tol.max_relative_error``.

    Returns
    -------
    bool
        True when the gain interval's standard error exceeds that share of the estimate.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e = Element(2.0, 0.01, 30.0)
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, Tolerances(), 10.0)
    >>> weak_gain(fit, Tolerances())
    False
    """
    lo, hi = fit.gain.ci
    g_sd = (hi - lo) / (2 * tol.z) if math.isfinite(hi - lo) else math.inf
    return not g_sd <= tol.max_relative_error * abs(fit.gain.estimate)


def hold_part(fit: ChannelFit, part: str, why: str) -> ChannelFit:
    """The same fit with the direction of ``part`` (``gain``, ``dynamics`` or ``delay``)
    withheld (``inconclusive``), the mismatch word read again, and the reason.

    Returns
    -------
    ChannelFit
        ``fit`` unchanged when that part names no direction.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e = Element(2.0, 0.01, 30.0)
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, Tolerances(), 10.0)
    >>> held = hold_part(fit, "gain", "unit")
    >>> held.gain.verdict, held.mismatch, held.reason
    ('inconclusive', 'yes', 'gain direction withheld: unit')
    """
    v = getattr(fit, part)
    if v.verdict in UNDECIDED:
        return fit
    fit = replace(fit, **{part: v.held()})
    return replace(
        fit,
        mismatch=mismatch_of(fit.gain.verdict, fit.dynamics.verdict, fit.delay.verdict),
        reason="; ".join(r for r in (fit.reason, f"{part} direction withheld: {why}") if r),
    )


def hold_delay(fit: ChannelFit, why: str) -> ChannelFit:
    """The same fit with its delay direction withheld (``inconclusive``) and the reason.

    Returns
    -------
    ChannelFit
        As `hold_part` of ``"delay"``.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e = Element(2.0, 0.01, 30.0)
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, Tolerances(), 10.0)
    >>> hold_delay(fit, "at the bound").delay.verdict
    'inconclusive'
    """
    return hold_part(fit, "delay", why)


def withhold(fit: ChannelFit, reason: str) -> ChannelFit:
    """The same fit with every verdict ``inconclusive`` (estimates kept) and a reason.

    No record length is promised: what withholds a whole channel (a fit that does not
    explain the data, a plant changing within the record, a missing channel, the noise
    model) is not cured by more of the same data.

    Returns
    -------
    ChannelFit
        The fit with ``mismatch`` ``inconclusive`` and ``reason`` extended.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e = Element(2.0, 0.01, 30.0)
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, Tolerances(), 10.0)
    >>> withhold(fit, "residuals not white").mismatch
    'inconclusive'
    """

    def held(v: Verdict) -> Verdict:
        return replace(v.held(), record_needed=math.nan)

    return replace(
        fit,
        gain=held(fit.gain),
        dynamics=held(fit.dynamics),
        delay=held(fit.delay),
        mismatch=INCONCLUSIVE,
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
    if v.verdict != INCONCLUSIVE:
        return v
    need = time_to_decide(v.estimate, v.ci, edges, length, direction_factor)
    if rel_se > gate and math.isfinite(need):
        need = max(need, length * (rel_se / gate) ** 2)
    if need <= length:
        # the interval clears already and another rule holds the verdict (a gain's sign
        # not established): a longer record is not what it takes
        need = math.nan
    return replace(v, record_needed=need)


def _gain(element, fitted: tuple, tol: Tolerances, integrating: bool, length: float, profile=None):
    """K_p/K_m = ρ α/α_p (the integrator-gain ratio ρ when integrating), delta method; or
    the ``profile`` (interval, interval at the direction level) where the fit gave one."""
    rho, alpha_p, cov, sd = fitted
    z = tol.z
    if integrating:
        g, g_sd = rho, sd[0]
    else:
        g, g_sd = static_gain_ratio(element.alpha, rho, alpha_p, cov)
    g_rel = g_sd / abs(g) if g != 0 else math.inf
    k = tol.z_direction / tol.z
    edges = tol.gain_edges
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
    edges = tol.time_constant_edges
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


def _delay(element, estimate: ChannelEstimate, sd: float, ts: float, tol: Tolerances) -> Verdict:
    """θ_p − θ_m against ± ``delay_samples`` on the estimate's interval (default Wald)."""
    z, dtheta = tol.z, estimate.dtheta
    d_ci = estimate.delay_ci
    if d_ci is None:
        d_ci = (dtheta - z * sd, dtheta + z * sd)
    delay = Verdict(
        delay_verdict(dtheta, *d_ci, ts, tol, -element.theta, estimate.delay_ci_direction),
        dtheta,
        tuple(d_ci),
    )
    edges = tol.delay_edges(ts)
    return _needed(delay, edges, estimate.length, 0.0, 1.0, tol.z_direction / tol.z)


def judge(
    element: Element, estimate: ChannelEstimate, tolerances: Tolerances, ts: float
) -> ChannelFit:
    """Table 2 verdicts of one channel from its estimated (ρ, α_p, Δθ) and their covariance.

    Each parameter is judged on its own: a gain or time-constant ratio whose relative
    standard error exceeds ``tolerances.max_relative_error`` is ``inconclusive`` (its
    linearised interval under-covers on weakly excited channels) unless the estimate gives
    a profile-likelihood interval. No estimate (``estimate.missing``): every verdict is
    ``inconclusive``. What withholds a verdict afterwards is in `mpmkit.detection._gates`.

    Parameters
    ----------
    element : Element
        The model's element (α and θ of the model).
    estimate : ChannelEstimate
    tolerances : Tolerances
    ts : float
        Sample time (the delay tolerance is in samples).

    Returns
    -------
    ChannelFit
        The estimate with its three verdicts and the mismatch word.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e = Element(2.0, 0.01, 30.0)
    >>> est = ChannelEstimate(False, 1.5, 0.01, 0.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, Tolerances(), 10.0)
    >>> fit.gain.verdict, fit.dynamics.verdict, fit.delay.verdict, fit.mismatch
    ('higher', 'none', 'none', 'yes')
    """
    if estimate.missing:
        return inconclusive_fit(estimate.integrating, estimate.missing)
    tol, length, cov = tolerances, estimate.length, estimate.cov
    rho, alpha_p, dtheta = estimate.rho, estimate.alpha_p, estimate.dtheta
    integrating = estimate.integrating
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    gain = _gain(element, (rho, alpha_p, cov, sd), tol, integrating, length, estimate.gain_profile)
    dynamics = _dynamics(
        element, alpha_p, sd, ts, tol, integrating, length, estimate.dynamics_profile
    )
    delay = _delay(element, estimate, sd[2], ts, tol)
    return ChannelFit(
        integrating=integrating,
        rho=float(rho),
        alpha_p=float(alpha_p),
        dtheta=float(dtheta),
        cov=cov,
        chi2_dof=float(estimate.chi2_dof),
        n_points=int(estimate.n_points),
        gain=gain,
        dynamics=dynamics,
        delay=delay,
        mismatch=mismatch_of(gain.verdict, dynamics.verdict, delay.verdict),
    )
