"""Profile-likelihood intervals of the delays: the scan over Δθ with the other parameters
refitted, and delays traded between channels.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

import mpmkit.detection.timedomain._linalg as _linalg
from mpmkit.detection.timedomain._linalg import (
    _complement,
    _GramScan,
    crossing,
    lstsq,
    pinv_solve,
    solve_gram,
)
from mpmkit.detection.timedomain._model import (
    RowModel,
    _channel_jacobian,
    _full_bounds,
    _longest,
    _whole_samples,
)

__all__ = []


def _scan_delay(
    model: RowModel,
    theta: np.ndarray,
    J: np.ndarray,
    c: int,
    grid: np.ndarray,
    fixed: tuple[int, ...] = (),
) -> np.ndarray:
    """Profile cost (SSR − SSR at θ̂) of Δθ_c over a whole-range grid, linearised in the others.

    At each trial delay the channel's own ρ_c and α_p columns are recomputed there; the other
    parameters enter through their Jacobian at the optimum, and everything is solved by
    least squares, so far-away local minima of a weakly excited channel are seen too.
    ``fixed``: indices of θ held where they are (not among the others).
    """
    k_rho, k_s, k_d = 3 * c, 3 * c + 1, 3 * c + 2
    others = [m for m in range(theta.size) if m not in (k_rho, k_s, k_d, *fixed)]
    base = model.residual_full(theta)
    ssr0 = float(base @ base)
    rho, s = theta[k_rho], theta[k_s]
    base -= rho * J[:, k_rho]  # residual without channel c (J[:, k_rho] = −basis)
    project_out = _complement(J, others)
    base = project_out(base)  # the others projected out once
    hs = 1e-4 * max(abs(s), 1.0) if not model.integrating[c] else 1e-4 * max(s, 1e-3)
    ts = model.ts
    whole = np.abs(grid / ts - np.round(grid / ts)) < 1e-9
    m0 = int(np.rint(grid[whole].min() / ts)) if whole.any() else 0
    # the channel's columns at Δθ = m0 samples: the response φ and ρ ∂φ/∂s (a difference
    # of responses, formed before any shift); whole samples more are shifts of them
    raw = model.raw_basis(c, s, m0 * ts)
    up = model.raw_basis(c, s + hs, m0 * ts)
    pole = [rho * (b - a) / hs for a, b in zip(raw, up, strict=True)]
    del up
    out = np.full(grid.size, np.nan)
    gram = _GramScan(J, others, base) if J.shape[0] > _linalg.LONG_RECORD and others else None
    if gram is not None:
        # a long record: every point from inner products, the whole-sample ones from one
        # pass over J (`RowModel.lagged`): no n × 2 projected copy
        ks = np.rint(grid[whole] / ts).astype(int) - m0
        if ks.size:
            (CJ, Cb), S = model.lagged([raw, pole], [J, base], int(ks.max()) + 1)
            for n, k in zip(np.flatnonzero(whole), ks, strict=True):
                ssr = gram.ssr(S[:, :, k], CJ[:, :, k], Cb[0, :, k])
                out[n] = math.nan if ssr is None else ssr - ssr0
        for n in np.flatnonzero(~whole):
            X = _channel_columns(model, c, rho, s, hs, grid[n])
            ssr = gram.ssr(X.T @ X, J.T @ X, X.T @ base)
            out[n] = math.nan if ssr is None else ssr - ssr0
    for n in np.flatnonzero(np.isnan(out)):  # the rest by projected least squares
        if whole[n]:
            k = int(np.rint(grid[n] / ts)) - m0
            X = np.column_stack([model.shifted(raw, k), model.shifted(pole, k)])
        else:
            X = _channel_columns(model, c, rho, s, hs, grid[n])
        X = project_out(X)
        coef = lstsq(X, base)
        out[n] = float(np.sum((base - X @ coef) ** 2)) - ssr0
    return out


def _channel_columns(model: RowModel, c: int, rho: float, s: float, hs: float, d: float):
    """[φ_c, ρ ∂φ_c/∂s] at Δθ_c = d (a fractional delay: filtered afresh, not cached)."""
    phi = model.shifted(model.raw_basis(c, s, d), 0)
    phi_h = model.shifted(model.raw_basis(c, s + hs, d), 0)
    return np.column_stack([phi, rho * (phi_h - phi) / hs])


#: A channel whose delay interval is wider than this many samples can trade its delay
#: for another channel's (`_traded_delays`).
TRADE_WIDTH = 1.0


def _traded_delays(
    model: RowModel,
    theta: np.ndarray,
    J: np.ndarray,
    profiles: list,
    sigma2: float,
    zs: tuple,
) -> list:
    """The delay intervals of `_profile_delay`, widened where a delay trades for another's.

    Under a slow PRBS the MVs move together and a weakly determined channel's delay (a
    wide interval) can trade for a well determined one's across whole samples: on the
    mill at 24 h PSE/CFF's estimate sat 2–5 samples late and PSE/SFW's interval, its
    neighbours held near their estimates by the linearised profile, left out the truth
    (87 % coverage). So at each whole sample just outside a channel's interval the cost
    is also profiled with each wide partner's delay scanned over whole samples
    (`_trade_cost`); while that cost is below the limit, the interval reaches out one
    sample more. A partner's delay in a trade within the limit lies where its own profile
    is within it, so its scan covers its widest interval and a sample each side. Returns
    the profiles in the same form.
    """
    ts = model.ts
    ssr0 = float(np.sum(model.residual_full(theta) ** 2))
    grids = {}
    for p, levels in enumerate(profiles):
        lo, hi = levels[0]
        if hi - lo > TRADE_WIDTH * ts:
            lo, hi = levels[-1]
            first = max(math.floor(lo / ts) - 1, math.ceil(-model.el[p].theta / ts - 1e-9))
            last = min(math.ceil(hi / ts) + 1, math.floor(_longest(model.el[p], ts, 40) / ts))
            grids[p] = np.arange(first, last + 1) * ts
    out = []
    for c, levels in enumerate(profiles):
        partners = [(p, g) for p, g in grids.items() if p != c and g.size]
        if not partners:
            out.append(levels)
            continue
        costs: dict[int, float] = {}

        def cost(m: int, c=c, partners=partners, costs=costs) -> float:
            if m not in costs:
                costs[m] = _trade_cost(model, theta, J, c, m * ts, partners) - ssr0
            return costs[m]

        span = (-model.el[c].theta, _longest(model.el[c], ts, 40))
        out.append(
            [
                _reach_out(ci, cost, span, z * z * sigma2, ts)
                for ci, z in zip(levels, zs, strict=True)
            ]
        )
    return out


def _trade_cost(model: RowModel, theta: np.ndarray, J: np.ndarray, c: int, d: float, partners):
    """The row's least cost with Δθ_c held at ``d`` and each partner's delay scanned over
    its grid (`_scan_delay`, the other parameters linearised at θ̂): the lowest over the
    partners."""
    t = theta.copy()
    t[3 * c + 2] = d
    Jd = J.copy(order="F")
    _channel_jacobian(model, t, c, Jd)
    ssr = float(np.sum(model.residual_full(t) ** 2))
    best = math.inf
    for p, grid in partners:
        scan = _scan_delay(model, t, Jd, p, grid, fixed=(3 * c + 2,))
        best = min(best, float(np.nanmin(scan)) + ssr)
    return best


def _reach_out(ci: tuple, cost, span: tuple, limit: float, ts: float) -> tuple[float, float]:
    """Interval ``ci`` reaching out, one whole sample at a time within ``span``, while
    ``cost`` (of the whole sample m) stays below ``limit``; the new end where the cost
    crosses the limit between the last sample below it and the first above."""
    ends = list(ci)
    for side, sign in ((0, -1), (1, 1)):
        edge = ends[side]
        m = math.floor(edge / ts) if sign < 0 else math.ceil(edge / ts)
        if abs(m * ts - edge) < 1e-9 * ts:
            m += sign
        prev = None
        while span[0] <= m * ts <= span[1]:
            v = cost(m)
            if v > limit:
                if prev is not None:
                    ends[side] = crossing(prev[0], prev[1], m * ts, v, limit)
                break
            prev = (m * ts, v)
            m += sign
        else:
            if prev is not None:  # below the limit out to the search range
                ends[side] = span[side]
    return min(ends[0], ci[0]), max(ends[1], ci[1])


def _profile_delay(
    model: RowModel, theta: np.ndarray, J: np.ndarray, c: int, sigma2: float, zs: tuple
) -> tuple[list[tuple[float, float]], tuple[float, float]]:
    """Profile-likelihood intervals of Δθ_c: {Δθ : min SSR − SSR_min ≤ z² σ²}, one per z,
    and the lowest point of the whole-range scan (profile cost, Δθ): below 0, the fit is
    not at its minimum (`_row_fit` starts again from there).

    Near the optimum the other parameters take Gauss–Newton steps from it and the cost is
    evaluated with the full nonlinear model; a scan over the whole delay range (whole
    samples, `_scan_delay`) adds every other region below the limit, so the interval of a
    channel whose cost has several minima spans them all. At the bound θ_p = 0 the interval
    is closed by the bound. Each level is searched for itself (the direction level too).
    """
    ts = model.ts
    k = 3 * c + 2
    others = [m for m in range(theta.size) if m != k]
    G_oo = (J.T @ J)[np.ix_(others, others)]  # the others' columns of J, never copied
    ssr0 = float(np.sum(model.residual_full(theta) ** 2))
    limits = [z * z * sigma2 for z in zs]
    top = max(limits)
    lower_bound = -model.el[c].theta
    upper_bound = _longest(model.el[c], ts, 40)
    # the others' steps stay within the fit's bounds (a weakly excited channel's delay
    # could otherwise step past the dead time the package supports)
    lo, hi = _full_bounds(model, theta.size)

    def profile(d: float) -> float:
        t = theta.copy()
        t[k] = d
        best = math.inf
        for _ in range(3):
            r = model.residual_full(t)
            best = min(best, float(np.sum(r**2)))
            g = (J.T @ -r)[others]
            step = solve_gram(G_oo, g, lambda g=g: pinv_solve(G_oo, g))
            t[others] += step
            np.clip(t, lo, hi, out=t)
        return best - ssr0

    walks = []
    for sign, bound in ((-1.0, lower_bound), (1.0, upper_bound)):
        pts = [(theta[k], 0.0)]
        step = 0.05 * ts
        while pts[-1][1] <= top:
            d = pts[-1][0] + sign * step
            if (d - bound) * sign >= 0:
                pts.append((bound, profile(bound)))
                break
            pts.append((d, profile(d)))
            step = min(step * 1.5, ts)
        walks.append(pts)
    grid = _whole_samples(lower_bound, upper_bound, ts)
    scan = _scan_delay(model, theta, J, c, grid)
    intervals = [
        _interval_at(walks, grid, scan, lim, (lower_bound, upper_bound)) for lim in limits
    ]
    n = int(np.argmin(scan)) if scan.size else -1
    return intervals, ((float(scan[n]), float(grid[n])) if n >= 0 else (0.0, float(theta[k])))


def _interval_at(walks, grid, scan, limit: float, bounds) -> tuple[float, float]:
    """The interval at one limit from the two walks out of the optimum and the scan."""
    ends = []
    for pts, bound in zip(walks, bounds, strict=True):
        end = bound
        for (d0, v0), (d1, v1) in itertools.pairwise(pts):
            if v1 > limit:
                end = crossing(d0, v0, d1, v1, limit)
                break
        ends.append(end)
    for n in np.flatnonzero(scan <= limit):
        # a region below the limit outside the local interval: reach out to its crossing
        if grid[n] < ends[0]:
            ends[0] = (
                grid[0] if n == 0 else crossing(grid[n], scan[n], grid[n - 1], scan[n - 1], limit)
            )
        elif grid[n] > ends[1]:
            last = n == grid.size - 1
            ends[1] = (
                grid[-1] if last else crossing(grid[n], scan[n], grid[n + 1], scan[n + 1], limit)
            )
    return ends[0], ends[1]
