"""Minimising a row's prediction-error cost: the delay grid, bounded least squares,
Gauss–Newton on long records, and the best start.
"""

from __future__ import annotations

import numpy as np
from scipy import optimize

import mpmkit.detection.timedomain._linalg as _linalg
from mpmkit.detection.timedomain._checks import ljung_box
from mpmkit.detection.timedomain._linalg import _singular, lstsq, solve_gram
from mpmkit.detection.timedomain._model import (
    RowModel,
    _bounds,
    _jacobian,
    _longest,
    _whole_samples,
)

__all__ = []


def _delay_grid(model: RowModel, eta: np.ndarray, sweeps: int = 2) -> np.ndarray:
    """Coordinate-wise search of each channel's Δθ over whole samples (others held)."""
    eta = eta.copy()
    for _ in range(sweeps):
        for c, e in enumerate(model.el):
            grid = _whole_samples(-e.theta, _longest(e, model.ts, 20), model.ts)
            eta[2 * c + 1] = grid[int(np.argmin(_grid_costs(model, eta, c, grid)))]
    return eta


def _grid_costs(model: RowModel, eta: np.ndarray, c: int, grid: np.ndarray) -> np.ndarray:
    """The row's cost (variable projection, `RowModel.project`) at each trial Δθ_c in ``grid``.

    At whole-sample points from inner products: with X_o the other columns (their
    channels' responses and the constants) and x_k the channel's response shifted by k
    samples, the least squares on [X_o, x_k] has the Gram matrix
    [[X_oᵀX_o, X_oᵀx_k], [x_kᵀX_o, x_kᵀx_k]], all of whose blocks come from one pass over
    the data (`RowModel.lagged`); the rest, and any point
    whose Gram matrix is too singular, by the projection itself.
    """
    ts = model.ts
    costs = np.full(grid.size, np.nan)
    whole = np.abs(grid / ts - np.round(grid / ts)) < 1e-9
    if whole.any():
        others = [model.basis(m, eta[2 * m], eta[2 * m + 1]) for m in range(len(model.cols))]
        X_o = np.column_stack([*others[:c], *others[c + 1 :], model.nuisance(eta[0::2])])
        t = model.target
        ks = np.rint(grid[whole] / ts).astype(int)
        m0 = int(ks.min())
        raw = model.raw_basis(c, eta[2 * c], m0 * ts)
        (C_o, C_t), S = model.lagged([raw], [X_o, t], int(ks.max()) - m0 + 1)
        G_oo, b_o, tt = X_o.T @ X_o, X_o.T @ t, float(t @ t)
        G = np.zeros((X_o.shape[1] + 1,) * 2)
        G[:-1, :-1] = G_oo
        for n, k in zip(np.flatnonzero(whole), ks - m0, strict=True):
            G[:-1, -1] = G[-1, :-1] = C_o[:, 0, k]
            G[-1, -1] = S[0, 0, k]
            b = np.append(b_o, C_t[0, 0, k])
            try:
                costs[n] = max(tt - float(b @ solve_gram(G, b, _singular)), 0.0)
            except np.linalg.LinAlgError:
                pass
    for n in np.flatnonzero(np.isnan(costs)):
        trial = eta.copy()
        trial[2 * c + 1] = grid[n]
        costs[n] = float(np.sum(model.project(trial)[1] ** 2))
    return costs


def _refine(model: RowModel, eta0: np.ndarray) -> np.ndarray:
    """Nonlinear least squares over η with ρ and the constants projected out (on a long
    record `_gauss_newton`, which holds one Jacobian instead of scipy's half dozen)."""
    if model.target.size > _linalg.LONG_RECORD:
        return _gauss_newton(model, eta0)
    lo, hi = _bounds(model)
    x0 = np.clip(eta0, lo + 1e-12, hi - 1e-12)
    sol = optimize.least_squares(
        lambda eta: model.project(eta)[1],
        x0,
        bounds=(lo, hi),
        method="trf",
        x_scale="jac",
        # stop when the cost moves by less than about 0.002 σ²: far below what the
        # intervals resolve, and a third of the evaluations of the default 1e-8
        ftol=min(1e-6, 0.004 / max(model.target.size, 1)),
        xtol=1e-10,
    )
    return sol.x


def _gauss_newton(model: RowModel, eta: np.ndarray, steps: int = 30) -> np.ndarray:
    """Damped Gauss–Newton on η: the step from the Jacobian of the full parameter vector
    (`_jacobian`, one n × p array), halved until the cost falls, η kept within its
    bounds; it stops when the cost moves by less than about 0.002 σ² (as `_refine`)."""
    lo, hi = _bounds(model)
    nc = len(model.cols)
    eta = np.clip(eta, lo + 1e-12, hi - 1e-12)
    beta, r = model.project(eta)
    cost = float(np.sum(r**2))
    tol = 0.002 * cost / max(r.size, 1)
    nl = [3 * c + k for c in range(nc) for k in (1, 2)]  # positions of η in θ
    for _ in range(steps):
        theta = np.concatenate(
            [np.ravel([[beta[c], eta[2 * c], eta[2 * c + 1]] for c in range(nc)]), beta[nc:]]
        )
        J = _jacobian(model, theta)
        step = lstsq(J, -r)[nl]
        del J
        for _half in range(12):
            trial = np.clip(eta + step, lo + 1e-12, hi - 1e-12)
            b_t, r_t = model.project(trial)
            c_t = float(np.sum(r_t**2))
            if c_t <= cost:
                break
            step = step / 2
        else:
            return eta
        moved = cost - c_t
        eta, beta, r, cost = trial, b_t, r_t, c_t
        if moved < tol:
            break
    return eta


def _best_start(model: RowModel, eta0: np.ndarray) -> np.ndarray:
    """A local fit from a delay grid and, when needed, one from the model's own parameters.

    The coordinate-wise grid over whole-sample delays puts each delay in the right
    sample interval (the cost has kinks at whole samples that a local search does not
    cross well). When that fit leaves residuals that are not white (Ljung–Box p < 0.01) a
    second start from the model's parameters is tried and the lower cost wins: with
    closed-loop MVs that move together (one set-point step) the grid can trade one
    channel's delay for another's.
    """
    first = _refine(model, _delay_grid(model, eta0))
    r = model.project(first)[1]
    if ljung_box(r) >= 0.01:
        return first
    second = _refine(model, eta0)
    return second if np.sum(model.project(second)[1] ** 2) < np.sum(r**2) else first
