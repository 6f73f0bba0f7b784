"""The autoregressive noise model H = 1/A(q) of a row: the AR fit, its order by BIC, and
the candidates ranked.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

import mpmkit.detection.timedomain._linalg as _linalg
from mpmkit.detection.timedomain._linalg import pinv_solve, solve_gram
from mpmkit.detection.timedomain._model import RowData, RowModel, response
from mpmkit.detection.timedomain._optimize import _refine

__all__ = ["ar_fit"]


#: Largest autoregressive order of the noise model.
AR_MAX_ORDER = 10


def ar_fit(v: list[np.ndarray], skip: int, max_order: int) -> np.ndarray:
    """AR polynomial [1, a_1 … a_p] of the residual series by least squares, p by BIC.

    Every order is fitted on the same samples (each segment from ``skip + max_order`` on),
    all from one Gram matrix of the lagged series, G[i, k] = Σ x(n − i) x(n − k), summed
    over blocks of rows: no n × p lag matrix (256 MB on a year of 10-s samples) is formed.

    Returns
    -------
    array
        [1, a_1 … a_p]; [1] when no segment is long enough.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy import signal
    >>> e = np.random.default_rng(0).standard_normal(5000)
    >>> x = signal.lfilter([1.0], [1.0, -0.6], e)
    >>> a = ar_fit([x], 0, 10)
    >>> a.size, round(float(a[1]), 1)
    (2, -0.6)
    """
    P = max_order
    segs = [x[skip:] for x in v if x.size - skip > 4 * P + 10]
    if not segs:
        return np.array([1.0])
    G = np.zeros((P + 1, P + 1))
    for x in segs:
        lags = sliding_window_view(x, P + 1)  # row m: x(m) … x(m + P)
        for a in range(0, lags.shape[0], _linalg.LAG_BLOCK):
            B = np.ascontiguousarray(lags[a : a + _linalg.LAG_BLOCK, ::-1])  # column i: x(n − i)
            G += B.T @ B
    n_tot = sum(x.size - P for x in segs)
    best, best_bic = np.array([1.0]), math.inf
    for p in range(P + 1):
        coef = np.zeros(0)
        if p:
            Gp, g = G[1 : p + 1, 1 : p + 1], G[1 : p + 1, 0]
            coef = solve_gram(Gp, g, lambda Gp=Gp, g=g: pinv_solve(Gp, g))
        rss = float(G[0, 0] - coef @ G[1 : p + 1, 0])
        bic = n_tot * math.log(max(rss, 1e-300) / n_tot) + p * math.log(n_tot)
        if bic < best_bic:
            best_bic, best = bic, np.concatenate([[1.0], -coef])
    return best


def _noise_model(
    white: RowModel, eta: np.ndarray, eta0: np.ndarray, data: RowData
) -> list[tuple[RowModel, np.ndarray]]:
    """Rank noise models by BIC of the innovations, each candidate refitted (best first).

    Candidates: white noise; AR(p) on the residual; and (1 − q⁻¹)·AR(p), an integrated
    disturbance such as a drifting ore hardness, for which the levels carry no information
    and the fit starts again from the model's parameters too (a strong drift biases the
    white fit it would otherwise start from). Iterated prefiltering: the AR part is
    re-estimated once from the refitted residual.
    """
    cands = [(white, eta)]
    for d in (0, 1):
        if d == 1 and not _drifts(cands):
            break
        model, e = white, eta
        for _ in range(2):
            beta, _ = model.project(e)
            poly = _ar_poly(_raw_residual(model, e, beta), data.skip, d)
            if poly.size == 1 or (
                poly.size == model.ar.size and np.allclose(poly, model.ar, atol=1e-3)
            ):
                break
            model = RowModel(white.el, white.cols, data, white.ts, white.integrating, poly)
            starts = [e, eta0] if d == 1 and model is not white else [e]
            fits = [_refine(model, s0) for s0 in starts]
            e = min(fits, key=lambda f: float(np.sum(model.project(f)[1] ** 2)))
        if model is not white:
            cands.append((model, e))
            model.drop_cache()  # long records: one candidate's responses in memory at a time
    return sorted(cands, key=lambda c: _bic(*c))


def _drifts(cands: list) -> bool:
    """Whether the levels' noise model has most of its power at low frequency: |A(1)| < 0.5,
    a noise gain above 2 at zero frequency (worth trying a differenced noise model)."""
    return len(cands) > 1 and abs(float(np.sum(cands[-1][0].ar))) < 0.5


def _ar_poly(resid: list[np.ndarray], skip: int, d: int) -> np.ndarray:
    """A(q) = (1 − q⁻¹)^d · AR(q), the AR part by BIC on the (differenced) residual."""
    series = resid if d == 0 else [np.diff(x) for x in resid]
    ar = ar_fit(series, max(skip - d, 0), AR_MAX_ORDER)
    return ar if d == 0 else np.convolve(ar, [1.0, -1.0])


def _bic(model: RowModel, eta: np.ndarray) -> float:
    """BIC per sample of a row fit: log σ²_e + k log N / N (k: noise-model order)."""
    r = model.project(eta)[1]
    n = max(r.size, 1)
    return math.log(max(float(np.sum(r**2)) / n, 1e-300)) + (model.ar.size - 1) * math.log(n) / n


def _noise_columns(model: RowModel, eta: np.ndarray, beta: np.ndarray) -> np.ndarray | None:
    """Jacobian columns of the noise model's AR coefficients at the fit (None for white).

    The prefiltered residual is ε = D(q)(1 + Σ a_k q⁻ᵏ) v, with v the raw residual and
    D = 1 − q⁻¹ for a differenced noise model (else 1), so ∂ε/∂a_k = q⁻ᵏ D(q) v. In closed
    loop these columns correlate with those of the channels (the MVs carry the noise's
    past through the controller, most of all at low frequency), so the channel intervals
    must carry the noise model's uncertainty: taken as known, a slow disturbance's pole
    traded against the static gains gave intervals several times too narrow.
    """
    diff = model.ar.size > 1 and abs(float(np.sum(model.ar))) < 1e-9
    p = model.ar.size - 1 - int(diff)
    if p < 1:
        return None
    cols = []
    raw = [np.r_[v[:1], np.diff(v)] if diff else v for v in _raw_residual(model, eta, beta)]
    for k in range(1, p + 1):
        cols.append(model.shifted(raw, k))
    return np.column_stack(cols)


def _raw_residual(model: RowModel, eta: np.ndarray, beta: np.ndarray) -> list[np.ndarray]:
    """Unfiltered residual per segment for given parameters (the noise model's input)."""
    out = []
    nc = len(model.cols)
    for s, (u, y) in enumerate(zip(model.data.u, model.data.y, strict=True)):
        pred = np.zeros(y.size)
        for k, s_k in enumerate(model.const_segments):
            if s_k == s:
                pred += beta[nc + k]
        first = nc + len(model.const_segments)
        for k, (s_k, c, _) in enumerate(model.free_spec):
            if s_k == s:
                pred += beta[first + k] * model.free_column(k, eta[2 * c], raw=True)
        for c, e in enumerate(model.el):
            a = model.alpha_of(c, eta[2 * c])
            j, ig = model.cols[c], model.integrating[c]
            pred += beta[c] * response(e, 1.0, a, eta[2 * c + 1], model.ts, u[:, j], ig)
        out.append(y - pred)
    return out
