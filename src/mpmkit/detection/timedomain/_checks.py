"""Residual tests of a fitted row: whiteness (Ljung–Box), correlation with the inputs, a
break within the record, the model's form, and omitted channels.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import linalg
from scipy.special import chdtrc

from mpmkit.detection.timedomain._linalg import pinv_solve, solve_gram
from mpmkit.detection.timedomain._model import RowModel, _full_bounds, mode_response

__all__ = ["break_test", "form_test", "input_correlation", "ljung_box", "omitted_test"]


#: The windows of past lags (samples) the residual is tested against: the short one is
#: sensitive to misfit within the channels' delays and first moves, the long one to misfit
#: over their settling (a first-order element fitted to a higher-order response).
INPUT_LAGS = (25, 100)


def _chi2_sf(stat: float, df: int) -> float:
    """P(χ²_df > stat), as ``scipy.stats.chi2.sf`` gives it (1 below 0, NaN for df < 1),
    from `scipy.special` alone: scipy.stats costs a second of start-up."""
    if df < 1:
        return math.nan
    return float(chdtrc(df, max(stat, 0.0)))


def input_correlation(model: RowModel, r: np.ndarray, lags: tuple[int, ...] = INPUT_LAGS) -> float:
    """p-value that the residual is uncorrelated with every MV of the row at lags 1…L, for
    each window L in ``lags``.

    The residual of a right model is uncorrelated with past inputs even in closed loop (an
    input at t − k depends on the noise up to t − k only); a correlation means the model
    structure does not fit (Ljung, *System Identification*, §16.6). For each MV, prefiltered
    like the residual, the correlations r = (r_1 … r_L) of a white residual have
    covariance P/N with P the Toeplitz matrix of the MV's own autocorrelation, so
    N rᵀP⁻¹r ~ χ²(L) (directions of P below 1e-6 of its largest eigenvalue are left out,
    and with them degrees of freedom). N Σ r_k² ~ χ²(L) holds only for a white MV: a
    closed loop's MVs are coloured, and that form would reject the true parameters. The
    smallest p-value over the MVs and windows is Bonferroni-corrected. The long window
    sees a first-order element's misfit of a slower mode, which the short one misses.

    Returns
    -------
    float
        The Bonferroni-corrected p-value that the residual is uncorrelated with past MVs.

    Examples
    --------
    >>> from mpmkit.detection.timedomain._model import _example_row, _jacobian
    >>> model, theta = _example_row()
    >>> J, r = _jacobian(model, theta), model.residual_full(theta)
    >>> bool(input_correlation(model, r) > 0.01)
    True
    """
    e = r - r.mean()
    n = e.size
    windows = [L for L in lags if n >= 4 * L]
    if not windows:
        return math.nan
    top = max(windows)
    se = math.sqrt(float(np.dot(e, e)))
    p_min, tests = 1.0, 0
    for j in model.cols:
        u = model._filter([x[:, j] for x in model.data.u])
        u = u - u.mean()
        su = math.sqrt(float(np.dot(u, u)))
        if su == 0 or se == 0:
            continue
        rk = np.array([np.dot(e[k:], u[:-k]) for k in range(1, top + 1)]) / (se * su)
        acf = np.array([np.dot(u[k:], u[: u.size - k]) for k in range(top)]) / (su * su)
        for L in windows:
            w, V = np.linalg.eigh(linalg.toeplitz(acf[:L]))
            keep = w > 1e-6 * w.max()
            q = V[:, keep].T @ rk[:L]
            stat = n * float(np.sum(q**2 / w[keep]))
            p_min = min(p_min, _chi2_sf(stat, int(keep.sum())))
            tests += 1
    return min(1.0, p_min * max(tests, 1))


#: The extra modes of the element-form test, as multiples of each channel's fitted pole:
#: faster ones, where a white dither's information lies and where a first-order element
#: fitted to slow step tests errs (slower modes show over the settling, which the
#: long window of the past-input test covers).
FORM_POLES = (10.0, 3.0)


#: Where `break_test` tries a change: these shares of the record.
BREAK_AT = (0.25, 0.5, 0.75)


def break_test(
    model: RowModel, theta: np.ndarray, J: np.ndarray, sigma2: float, integrating: bool = False
) -> float:
    """p-value that the row's channel parameters held over the whole record (a score test
    for a change at a quarter, half or three quarters of it, Bonferroni over the three).

    The alternative: every channel's gain ρ takes another value after the split, its
    Jacobian column there added to the fit linearised at the optimum; the drop in cost
    over σ² is χ²(rank) without a change (Lagrange multiplier test, the Chow test's score
    form). Only gains: they enter linearly, while a pole on its bound or a delay at a
    kink has a score of its own at the optimum. ``integrating`` chooses the gains tested:
    those of the channels with a pole (False), or of the integrating channels (True),
    whose regressor, the integral of an MV the loop moves, is not stationary, so that the
    χ² reference holds only roughly and the caller judges them at a stricter level. A plant
    that changes within the record is fitted as an average of before and after, with an
    interval as narrow as a constant plant's: a gain ×1.3 ramped in half way came out
    1.19 [1.16, 1.23].

    Returns
    -------
    float
        The p-value that the parameters stay the same over the record (NaN where the
        test cannot be made).

    Examples
    --------
    >>> from mpmkit.detection.timedomain._model import _example_row, _jacobian
    >>> model, theta = _example_row()
    >>> J, r = _jacobian(model, theta), model.residual_full(theta)
    >>> bool(break_test(model, theta, J, 0.01) > 0.001)
    True
    """
    n, p = J.shape
    if not sigma2 > 0 or n < 8 * p:
        return math.nan
    r = model.residual_full(theta)
    # a parameter on its bound (an integrating pole at 0, a delay at θ_p = 0) is held
    # there: its column's score is not 0 at the optimum, and would pass as a change
    lo, hi = _full_bounds(model, theta.size)
    free = [m for m in range(p) if not (theta[m] <= lo[m] + 1e-9 or theta[m] >= hi[m] - 1e-9)]
    Jf = J[:, free]
    G = Jf.T @ Jf
    best = 1.0
    # an integrating channel's gain apart: its score's χ² holds only roughly (p = 2.5e-5
    # on one of 100 matched JT rows), so it has its own level (`_pmr`)
    gains = [3 * c for c in range(len(model.cols)) if model.integrating[c] == integrating]
    if not gains:
        return math.nan
    for share in BREAK_AT:
        k = int(share * n)
        Ja = J[k:, gains]
        g = Ja.T @ r[k:]
        C = Jf[k:].T @ Ja  # Jᵀ J_after
        A = Ja.T @ Ja - C.T @ pinv_solve(G, C)
        rank = int(np.linalg.matrix_rank(A, hermitian=True))
        if rank == 0:
            continue
        stat = float(g @ np.linalg.pinv(A, hermitian=True, rcond=1e-10) @ g) / sigma2
        best = min(best, _chi2_sf(stat, rank))
    return min(1.0, best * len(BREAK_AT))


def form_test(model: RowModel, theta: np.ndarray, J: np.ndarray, sigma2: float) -> float:
    """p-value that every channel has the model's element form (a score test).

    Per channel, the response of its MV through modes 10× and 3× faster than the fitted
    pole (`FORM_POLES`; an integrating channel: one mode at the MPC's horizon of 20 samples),
    with the fitted gain and delay, is added to the fit linearised at the optimum; the
    drop in cost, over σ², is χ²(k) when those modes are absent (Lagrange multiplier
    test; Ljung, *System Identification*, §16.4). A first-order element fitted to a
    response with a fast and a slow part passes the residual tests, because other
    parameters absorb the misfit, and names directions that depend on the band the data
    excite (a gain and time-constant ratio well below 1 where step tests give 1); this test
    sees such a missing mode, faster or slower than the element's.

    Returns
    -------
    float
        The p-value that the channels hold no faster or slower mode.

    Examples
    --------
    >>> from mpmkit.detection.timedomain._model import _example_row, _jacobian
    >>> model, theta = _example_row()
    >>> J, r = _jacobian(model, theta), model.residual_full(theta)
    >>> bool(form_test(model, theta, J, 0.01) > 0.01)
    True
    """
    modes = []
    for c in range(len(model.cols)):
        a = model.alpha_of(c, theta[3 * c + 1])
        integ = model.integrating[c] or not a > 0
        modes += [
            (c, ap) for ap in ([1.0 / (20 * model.ts)] if integ else [f * a for f in FORM_POLES])
        ]
    if not modes or not sigma2 > 0:
        return math.nan

    def column(m: int) -> np.ndarray:
        c, ap = modes[m]
        e, j = model.el[c], model.cols[c]
        th = e.theta + theta[3 * c + 2]
        return model._filter([mode_response(e.k, ap, th, model.ts, u[:, j]) for u in model.data.u])

    return _score_p(model, theta, J, sigma2, len(modes), column)


def omitted_test(model: RowModel, theta: np.ndarray, J: np.ndarray, sigma2: float) -> dict:
    """Per MV of ``RowData.empty`` (those the row has no element for, that move), the p-value
    that the CV does not respond to it (a score test of the channel the model leaves out;
    Bonferroni over the MVs tested).

    Each MV's response through a unit first-order mode at the row's slowest and fastest
    fitted pole (an integrating row: one mode at the MPC's horizon of 20 samples), with
    the row's shortest fitted delay, is
    added to the fit linearised at the optimum; the drop in cost over σ² is χ²(k) when
    the CV does not respond to it (Lagrange multiplier test). A channel the plant has and
    the model lacks is otherwise absorbed by the row's channels whose MVs move with it: a
    furnace whose O₂ responds to FEED (gain 0.01 %/(t/h), τ 4 min) against a model without
    O2/FEED fitted matched O2/FUEL `lower` 0.862 [0.821, 0.903], every residual test passed.

    Returns
    -------
    dict
        Per MV of ``RowData.empty`` the p-value that the CV does not respond to it.

    Examples
    --------
    >>> from mpmkit.detection.timedomain._model import _example_row, _jacobian
    >>> model, theta = _example_row()
    >>> J, r = _jacobian(model, theta), model.residual_full(theta)
    >>> omitted_test(model, theta, J, 0.01)
    {}
    """
    empty = model.data.empty
    if not empty or not sigma2 > 0:
        return {}
    poles = [model.alpha_of(c, theta[3 * c + 1]) for c in range(len(model.cols))]
    poles = [a for a, integ in zip(poles, model.integrating, strict=True) if not integ and a > 0]
    poles = sorted({min(poles), max(poles)}) if poles else [1.0 / (20 * model.ts)]
    delay = max(min(e.theta + theta[3 * c + 2] for c, e in enumerate(model.el)), 0.0)
    out = {}
    for j in empty:

        def column(m: int, j: int = j) -> np.ndarray:
            a = poles[m]
            return model._filter(
                [mode_response(a, a, delay, model.ts, u[:, j]) for u in model.data.u]
            )

        p = _score_p(model, theta, J, sigma2, len(poles), column)
        if math.isfinite(p):
            out[j] = min(1.0, p * len(empty))
    return out


def _score_p(model: RowModel, theta: np.ndarray, J: np.ndarray, sigma2: float, k: int,
             column) -> float:  # fmt: skip
    """p-value of the Lagrange multiplier test of adding the ``k`` columns ``column(m)``
    to the fit linearised at ``theta`` (Jacobian ``J``): the drop in cost over σ², χ²."""
    # the score test from inner products only: at most two n-long columns at a time (a
    # year of 10-s samples holds 25 MB per column; the pairs are computed again)
    r = model.residual_full(theta)
    XtX, JtX, Xr = np.zeros((k, k)), np.zeros((J.shape[1], k)), np.zeros(k)
    for m in range(k):
        x = column(m)
        JtX[:, m], Xr[m], XtX[m, m] = J.T @ x, x @ r, x @ x
        for q in range(m):
            XtX[m, q] = XtX[q, m] = x @ column(q)
    G, Jr = J.T @ J, J.T @ r
    B = solve_gram(G, JtX, lambda: pinv_solve(G, JtX))
    A = XtX - JtX.T @ B  # the modes' Gram with J's columns projected out
    g = Xr - B.T @ Jr
    d = np.sqrt(np.maximum(np.diag(A), 0.0))
    ok = d > 1e-9 * max(float(np.sqrt(np.max(np.diag(XtX)))), 1e-300)
    if not ok.any():
        return math.nan
    A, g, d = A[np.ix_(ok, ok)], g[ok], d[ok]
    w, V = np.linalg.eigh(A / np.outer(d, d))
    keep = w > 1e-8 * w.max()
    drop = float(np.sum((V[:, keep].T @ (g / d)) ** 2 / w[keep]))
    return _chi2_sf(drop / sigma2, int(keep.sum()))


def ljung_box(e: np.ndarray, lags: int = 20, n_params: int = 0) -> float:
    """p-value of the Ljung–Box test that ``e`` is white (Ljung & Box, 1978).

    Returns
    -------
    float
        The p-value; NaN for a series shorter than 3 × ``lags`` or without variance.

    Examples
    --------
    >>> import numpy as np
    >>> p = ljung_box(np.random.default_rng(0).standard_normal(1000))
    >>> bool(0.01 < p <= 1.0)
    True
    """
    e = e - e.mean()
    n = e.size
    if n < 3 * lags:
        return math.nan
    denom = float(np.dot(e, e))
    if denom <= 0:
        return math.nan
    r = np.array([np.dot(e[k:], e[:-k]) / denom for k in range(1, lags + 1)])
    q = n * (n + 2) * float(np.sum(r**2 / (n - np.arange(1, lags + 1))))
    return _chi2_sf(q, max(lags - n_params, 1))
