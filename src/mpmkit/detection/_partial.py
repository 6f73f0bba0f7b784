"""Partial cross-correlation of arrays (paper eq. 5–7) and its Bartlett band.

The numerical core of `mpmkit.detection.partial_correlation`: lagged regressors, least-squares
residuals, the cross-correlation and the variance of a cross-correlation of two
autocorrelated series under independence, Var r(k) ≈ (1/N) Σ_m r_uu(m) r_ee(m) (Bartlett).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtri

__all__ = ["bartlett_sd", "lagged", "partial_cross_correlation", "residual", "xcorr"]


def lagged(x: np.ndarray, lags: range) -> np.ndarray:
    """Columns x(t − k) for k in ``lags`` (zero outside the record), x of shape (n, m).

    Returns
    -------
    (n, m · len(lags)) array
        One block of m columns per lag, in the order of ``lags``.

    Examples
    --------
    >>> lagged(np.arange(1.0, 4.0)[:, None], range(-1, 2)).tolist()
    [[2.0, 1.0, 0.0], [3.0, 2.0, 1.0], [0.0, 3.0, 2.0]]
    """
    n = x.shape[0]
    cols = []
    for k in lags:
        shifted = np.zeros_like(x)
        if k >= 0:
            shifted[k:] = x[: n - k] if k < n else 0.0
        else:
            shifted[:k] = x[-k:]
        cols.append(shifted)
    return np.hstack(cols) if cols else np.zeros((n, 0))


def residual(target: np.ndarray, regressors: np.ndarray) -> np.ndarray:
    """Least-squares residual of target (n, m) on regressors (n, p) with an intercept.

    Returns
    -------
    (n, m) array

    Examples
    --------
    >>> t = np.arange(5.0)[:, None]
    >>> bool(np.allclose(residual(2 * t + 1, t), 0))
    True
    """
    X = np.hstack([np.ones((regressors.shape[0], 1)), regressors])
    coef, *_ = np.linalg.lstsq(X, target, rcond=None)
    return target - X @ coef


def xcorr(a: np.ndarray, b: np.ndarray, max_lag: int) -> np.ndarray:
    """r(k) = Σ_t a(t) b(t + k) / (N σ_a σ_b), k = 0 … max_lag (zero when one is flat).

    Returns
    -------
    (max_lag + 1,) array

    Examples
    --------
    >>> a = np.array([1.0, -1.0, 1.0, -1.0])
    >>> xcorr(a, a, 1).tolist()
    [1.0, -0.75]
    """
    n = a.size
    a = a - a.mean()
    b = b - b.mean()
    den = n * a.std() * b.std()
    if den == 0 or not math.isfinite(den):
        return np.zeros(max_lag + 1)
    return np.array([np.dot(a[: n - k], b[k:]) for k in range(max_lag + 1)]) / den


def _acf(a: np.ndarray, max_lag: int) -> np.ndarray:
    a = a - a.mean()
    n = a.size
    nfft = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(a, nfft)
    r = np.fft.irfft(f * np.conj(f), nfft)[: max_lag + 1]
    return r / r[0] if r[0] > 0 else np.zeros(max_lag + 1)


def bartlett_sd(a: np.ndarray, b: np.ndarray) -> float:
    """sd of a cross-correlation estimate of independent a, b (Bartlett), with a floor 1/√N.

    Returns
    -------
    float

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> a, b = rng.standard_normal((2, 400))
    >>> round(bartlett_sd(a, b) * 20, 1)  # white series: about 1/√N
    1.0
    """
    n = a.size
    m = min(n - 1, max(50, n // 4))
    ra, rb = _acf(a, m), _acf(b, m)
    var = (1.0 + 2.0 * np.sum(ra[1:] * rb[1:])) / n
    return math.sqrt(max(var, 1.0 / n))


def partial_cross_correlation(
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    max_lag: int = 50,
    fir_lags: int = 10,
    confidence: float = 0.95,
) -> tuple[np.ndarray, float]:
    """Cross-correlation of x and y after removing two-sided FIR fits on z (eq. 5–7).

    Parameters
    ----------
    x, y : (n,) arrays
        The two signals (ε_u from x, ε_e from y).
    z : (n, m) array
        Conditioning signals, each entering over lags −fir_lags … fir_lags.
    max_lag : int
        Correlation at lags 0 … max_lag of x(t) with y(t + k).
    confidence : float
        Level of the Bartlett significance band.

    Returns
    -------
    corr : (max_lag + 1,) array
    band : float
        Half-width of the significance band of one lag (and of their mean).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> z = rng.standard_normal((2000, 1))
    >>> x = z[:, 0] + rng.standard_normal(2000)
    >>> y = z[:, 0] + rng.standard_normal(2000)  # x and y share only z
    >>> corr, band = partial_cross_correlation(x, y, z, max_lag=5, fir_lags=2)
    >>> corr.shape, bool(np.all(np.abs(corr) < 2 * band))
    ((6,), True)
    """
    z = np.asarray(z, dtype=float).reshape(len(x), -1)
    Z = lagged(z, range(-fir_lags, fir_lags + 1))
    ex = residual(np.asarray(x, dtype=float)[:, None], Z)[:, 0]
    ey = residual(np.asarray(y, dtype=float)[:, None], Z)[:, 0]
    zq = float(ndtri(0.5 + confidence / 2))
    return xcorr(ex, ey, max_lag), zq * bartlett_sd(ex, ey)
