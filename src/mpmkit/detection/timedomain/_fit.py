"""The prediction-error fit of one CV row (the package docstring): the starting point, the
noise model, the fit and its intervals and tests.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

import mpmkit.detection.timedomain._linalg as _linalg
from mpmkit.detection._estimate import ChannelEstimate
from mpmkit.detection.timedomain._checks import (
    break_test,
    form_test,
    input_correlation,
    ljung_box,
    omitted_test,
)
from mpmkit.detection.timedomain._intervals import _profile_delay, _traded_delays
from mpmkit.detection.timedomain._linalg import inverse_curvature
from mpmkit.detection.timedomain._model import RowData, RowModel, _jacobian, _log_to_pole
from mpmkit.detection.timedomain._noise import _bic, _noise_columns, _noise_model
from mpmkit.detection.timedomain._optimize import _best_start, _refine
from mpmkit.detection.timedomain._profiles import _profile_ratios, edge_cost
from mpmkit.models import Element
from mpmkit.verdicts import Tolerances

__all__ = ["DEFAULT_Z", "EdgeCost", "RowFit", "fit_row", "fit_row_with_edges"]


@dataclass(frozen=True)
class RowFit:
    """Fitted parameters of one row: per channel (ρ, α_p, Δθ), their covariance, noise.

    ``cov[c]`` is the 3 × 3 covariance of (ρ, α_p, Δθ) of column ``cols[c]`` from the
    Gauss–Newton curvature; ``delay_ci[c]`` the profile-likelihood interval of Δθ.

    Examples
    --------
    >>> from mpmkit.detection.timedomain._model import _example_row, _jacobian
    >>> model, theta = _example_row()
    >>> J, r = _jacobian(model, theta), model.residual_full(theta)
    >>> from mpmkit.detection.timedomain import fit_row
    >>> f = fit_row(model.el, [0], model.data, 1.0, [False], noise_model=False)
    >>> f.cols, bool(abs(f.rho[0] - 1.0) < 0.05), f.estimates([False], 400.0)[0].n_points
    ((0,), True, 400)
    """

    cols: tuple[int, ...]
    rho: np.ndarray
    alpha: np.ndarray
    dtheta: np.ndarray
    cov: np.ndarray
    delay_ci: tuple[tuple[float, float], ...]
    delay_ci_direction: tuple[tuple[float, float], ...]
    sigma: float
    ar: np.ndarray
    ljung_box_p: float
    n_cost: int
    noise_sensitive: str = ""
    input_correlation_p: float = math.nan
    gain_ci: tuple = ()
    dynamics_ci: tuple = ()
    form_p: float = math.nan
    break_p: float = math.nan
    #: `break_test` of the integrating channels' gains (its own, stricter level)
    break_integrating_p: float = math.nan
    #: `omitted_test`: per MV of ``RowData.empty``, p that the CV does not respond to it
    omitted_p: dict = field(default_factory=dict)
    #: the joint covariance of every channel's (ρ, α_p, Δθ), in the order of ``cols``
    #: (3 n × 3 n): what draws of the whole row need (`mpmkit.relevance`)
    joint_cov: np.ndarray | None = None

    def estimates(self, integrating: list[bool], length: float) -> list[ChannelEstimate]:
        r"""The row's channels as `ChannelEstimate`\ s, in the order of ``cols``.

        Returns
        -------
        list of ChannelEstimate
            Per channel its (ρ, α_p, Δθ), covariance, profile intervals, the record
            ``length`` and the number of samples of the cost.
        """
        return [
            ChannelEstimate(
                integrating[c],
                self.rho[c],
                self.alpha[c],
                self.dtheta[c],
                self.cov[c],
                delay_ci=self.delay_ci[c],
                delay_ci_direction=self.delay_ci_direction[c],
                gain_profile=self.gain_ci[c] or None,
                dynamics_profile=self.dynamics_ci[c] or None,
                length=length,
                n_points=self.n_cost,
            )
            for c in range(len(self.cols))
        ]


#: (channel, "gain" | "dynamics", ratio) → `edge_cost` over σ²: the cost of a ratio held at
#: a tolerance edge. It holds the row's model: drop it once the verdicts are made.
EdgeCost = Callable[[int, str, float], float]
#: Normal quantile of the intervals when no tolerances are given (95 %, to two decimals).
DEFAULT_Z = 1.96


def fit_row(
    elements: list[Element],
    cols: list[int],
    data: RowData,
    ts: float,
    integrating: list[bool],
    z: float = DEFAULT_Z,
    noise_model: bool = True,
    tol: Tolerances | None = None,
) -> RowFit:
    """Fit every channel of one row (the prediction-error fit of the package docstring).

    Parameters
    ----------
    elements : list of Element
        The model's elements of the fitted channels (the starting point of the fit).
    cols : list of int
        The MV index of each element.
    data : RowData
        The row's signals per segment.
    ts : float
        Sample time, model time unit.
    integrating : list of bool
        Per channel: the plant pole is fitted as α_p ≥ 0 (an integrating model channel)
        rather than as log α_p.
    z : float
        Normal quantile of the intervals (`DEFAULT_Z` for 95 %); also that of the delay
        interval a direction must clear.
    noise_model : bool
        Fit an autoregressive noise model (True) or take the noise as white.
    tol : Tolerances, optional
        The verdicts' tolerances: given, a gain or time-constant ratio too weakly
        estimated for its Wald interval (`_profile_ratios`) whose Wald interval would
        decide its verdict gets profile-likelihood intervals (``gain_ci``,
        ``dynamics_ci``); the quantiles are then those of ``tol.confidence`` and
        ``tol.direction_confidence``.

    Returns
    -------
    RowFit
        Per channel the fitted (ρ, α_p, Δθ), covariance and intervals; the noise model
        and the residual tests of the row.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> from mpmkit.detection.timedomain import response
    >>> e = Element.fotd(gain=2.0, time_constant=8.0, delay=3.0)
    >>> u = np.random.default_rng(0).standard_normal((300, 1))
    >>> y = response(e, 1.0, None, 0.0, 1.0, u[:, 0])
    >>> f = fit_row([e], [0], RowData([u], [y], 0), 1.0, [False], noise_model=False)
    >>> round(float(f.rho[0]), 6), round(float(f.dtheta[0]), 6)
    (1.0, 0.0)
    """
    return fit_row_with_edges(elements, cols, data, ts, integrating, z, noise_model, tol)[0]


def fit_row_with_edges(
    elements: list[Element],
    cols: list[int],
    data: RowData,
    ts: float,
    integrating: list[bool],
    z: float = DEFAULT_Z,
    noise_model: bool = True,
    tol: Tolerances | None = None,
) -> tuple[RowFit, EdgeCost | None]:
    """`fit_row`, and the cost of each ratio held at a tolerance edge (`edge_cost`).

    Returns
    -------
    RowFit
        As `fit_row`.
    callable or None
        (channel, ``"gain"`` | ``"dynamics"``, ratio) → the rise of the row's cost, in
        σ², with that ratio held there and the row refitted; None without ``tol`` and on
        a long record. It holds the row's model and its caches.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> from mpmkit.verdicts import Tolerances
    >>> from mpmkit.detection.timedomain import response
    >>> e = Element.fotd(gain=2.0, time_constant=8.0, delay=3.0)
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal((300, 1))
    >>> y = response(e, 1.0, None, 0.0, 1.0, u[:, 0]) + 0.1 * rng.standard_normal(300)
    >>> data = RowData([u], [y], 0)
    >>> f, edge = fit_row_with_edges([e], [0], data, 1.0, [False], noise_model=False,
    ...                              tol=Tolerances())
    >>> edge(0, "gain", 1.5) > 100
    True
    """
    z_direction = z
    if tol is not None:
        z, z_direction = tol.z, tol.z_direction
    # an integrating channel starts at α_p = 0, a sum of elements at its reference's pole
    # (its other parts' poles scale with it: at 0 they would all integrate)
    eta = np.ravel(
        [
            [(e.alpha if len(e.parts) > 1 else 0.0) if ig else math.log(e.alpha), 0.0]
            for e, ig in zip(elements, integrating, strict=True)
        ]
    )
    white = RowModel(elements, cols, data, ts, integrating)
    eta0 = eta
    eta = _best_start(white, eta)
    if not noise_model:
        return _row_fit(white, eta, z, z_direction, tol)
    ranked = _noise_model(white, eta, eta0, data)
    fit, edge = _row_fit(*ranked[0], z, z_direction, tol)
    return replace(fit, noise_sensitive=_sensitivity(ranked, fit)), edge


#: Noise models whose BIC (over the whole record) is within this of the best are plausible
#: alternatives; a fit whose channel parameters move between them by more than
#: `SENSITIVITY_SD` of their standard errors depends on the noise model.
PLAUSIBLE_BIC, SENSITIVITY_SD = 10.0, 2.0


def _sensitivity(ranked: list, fit: RowFit) -> str:
    """Why the fit depends on the noise model ('' when the plausible alternatives agree)."""
    best_model, best_eta = ranked[0]
    n = best_model.target.size
    b0 = _bic(best_model, best_eta)
    for model, eta in ranked[1:]:
        if (_bic(model, eta) - b0) * n > PLAUSIBLE_BIC:
            continue
        beta, _ = model.project(eta)
        for c in range(len(fit.cols)):
            sd_rho, sd_d = np.sqrt(np.diag(fit.cov[c]))[[0, 2]]
            floor = 1e-3 * abs(fit.rho[c])  # far below any tolerance: rounding on clean data
            moved = abs(beta[c] - fit.rho[c]) > max(SENSITIVITY_SD * sd_rho, floor)
            moved |= abs(eta[2 * c + 1] - fit.dtheta[c]) > max(SENSITIVITY_SD * sd_d, model.ts)
            if not model.integrating[c] and fit.alpha[c] > 0:
                # the pole on a log scale: log α_p has standard error sd(α_p)/α_p
                sd_log = math.sqrt(max(fit.cov[c][1, 1], 0.0)) / fit.alpha[c]
                shift = abs(eta[2 * c] - math.log(fit.alpha[c]))
                moved |= shift > max(SENSITIVITY_SD * sd_log, 1e-3)
            if moved:
                return (
                    f"the fit depends on the noise model: with an AR({model.ar.size - 1}) noise "
                    f"model (almost as likely by BIC) the gain ratio of MV column "
                    f"{fit.cols[c] + 1} is {beta[c]:.3g} against {fit.rho[c]:.3g}, "
                    f"its delay change {eta[2 * c + 1] / model.ts:+.2f} against "
                    f"{fit.dtheta[c] / model.ts:+.2f} samples"
                )
    return ""


#: A delay scan point this many σ² below the fit's cost restarts the fit from it.
RESTART_BELOW = 1.0


def _row_fit(
    model: RowModel,
    eta: np.ndarray,
    z: float,
    z_direction: float,
    tol: Tolerances | None = None,
    restart: bool = True,
) -> tuple[RowFit, EdgeCost | None]:
    """Covariance from the Gauss–Newton curvature, delay intervals from the profile.

    When a channel's delay scan finds a cost below the fit's (MVs that move together under
    a slow PRBS let one channel's delay trade for another's, and the fit can stop in the
    wrong trade), the fit starts once more from that delay and the lower cost is kept."""
    beta, r = model.project(eta)
    nc = len(model.cols)
    theta = np.concatenate(
        [np.ravel([[beta[c], eta[2 * c], eta[2 * c + 1]] for c in range(nc)]), beta[nc:]]
    )
    J = _jacobian(model, theta)
    n_par = theta.size + model.ar.size - 1
    sigma2 = float(np.sum(r**2)) / max(r.size - n_par, 1)
    nuisance = _noise_columns(model, eta, beta)
    cov_full = sigma2 * inverse_curvature(J, nuisance=nuisance)
    alpha, cov, joint = _channel_covariances(model, theta, cov_full)
    found = [_profile_delay(model, theta, J, c, sigma2, (z, z_direction)) for c in range(nc)]
    profiles = [f[0] for f in found]
    worst = min(range(nc), key=lambda c: found[c][1][0]) if nc else -1
    if restart and nc and found[worst][1][0] < -RESTART_BELOW * sigma2:
        again = eta.copy()
        again[2 * worst + 1] = found[worst][1][1]
        again = _refine(model, again)
        if np.sum(model.project(again)[1] ** 2) < np.sum(r**2):
            return _row_fit(model, again, z, z_direction, tol, restart=False)
    if nc > 1 and J.shape[0] <= _linalg.LONG_RECORD:
        profiles = _traded_delays(model, theta, J, profiles, sigma2, (z, z_direction))
    cov_fixed = cov_full if nuisance is None else sigma2 * inverse_curvature(J)
    ratios = [
        _profile_ratios(model, theta, cov_fixed, cov_full, c, sigma2, tol)
        if tol is not None
        else ([], [])
        for c in range(nc)
    ]
    fit = replace(
        _assemble(model, theta, (alpha, cov, profiles, ratios), (J, r, sigma2)), joint_cov=joint
    )
    long = J.shape[0] > _linalg.LONG_RECORD
    if tol is None or long or not sigma2 > 0:
        return fit, None
    return fit, lambda c, kind, value: edge_cost(model, theta, c, kind, value) / sigma2


def _channel_covariances(model: RowModel, theta: np.ndarray, cov_full: np.ndarray):
    """Per channel the plant pole and the 3 × 3 covariance of (ρ, α_p, Δθ), and the joint
    covariance of all channels' (ρ, α_p, Δθ)."""
    nc = len(model.cols)
    cov = np.zeros((nc, 3, 3))
    alpha = np.zeros(nc)
    scale = np.ones(3 * nc)
    for c in range(nc):
        blk = cov_full[3 * c : 3 * c + 3, 3 * c : 3 * c + 3].copy()
        alpha[c] = model.alpha_of(c, theta[3 * c + 1])
        if not model.integrating[c]:
            # from (ρ, log α_p, Δθ) to (ρ, α_p, Δθ)
            blk = _log_to_pole(blk, alpha[c])
            scale[3 * c + 1] = alpha[c]
        cov[c] = blk
    with np.errstate(invalid="ignore"):
        joint = cov_full[: 3 * nc, : 3 * nc] * np.outer(scale, scale)
    return alpha, cov, joint


def _assemble(model: RowModel, theta: np.ndarray, channels: tuple, cost: tuple) -> RowFit:
    """The `RowFit` of the fitted ``theta``: ``channels`` = (poles, covariances, delay
    profiles, ratio profiles), ``cost`` = (Jacobian, residuals, σ²), and the residual
    tests."""
    alpha, cov, profiles, ratios = channels
    J, r, sigma2 = cost
    nc = len(model.cols)
    return RowFit(
        cols=tuple(model.cols),
        rho=theta[0 : 3 * nc : 3].copy(),
        alpha=alpha,
        dtheta=theta[2 : 3 * nc : 3].copy(),
        cov=cov,
        delay_ci=tuple(p[0] for p in profiles),
        delay_ci_direction=tuple(p[1] for p in profiles),
        sigma=math.sqrt(sigma2),
        ar=model.ar,
        ljung_box_p=ljung_box(r, n_params=model.ar.size - 1),
        n_cost=int(r.size),
        input_correlation_p=input_correlation(model, r),
        form_p=form_test(model, theta, J, sigma2),
        break_p=break_test(model, theta, J, sigma2)
        if J.shape[0] <= _linalg.LONG_RECORD
        else math.nan,
        break_integrating_p=(
            break_test(model, theta, J, sigma2, integrating=True)
            if J.shape[0] <= _linalg.LONG_RECORD
            else math.nan
        ),
        omitted_p=omitted_test(model, theta, J, sigma2),
        gain_ci=tuple(tuple(g) for g, _ in ratios),
        dynamics_ci=tuple(tuple(d) for _, d in ratios),
    )
