"""Spectral core: the full cross-spectral matrix of many signals in one FFT pass.

Convention (that of ``scipy.signal.csd``): ``S[a, b](f) = E[X_a(f)* X_b(f)]``, so
``S[a, b] == scipy.signal.csd(x[a], x[b], ...)``. Swapping the arguments conjugates.

All functions take the frequency axis last and return arrays, never tuples whose length
depends on flags.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from mpmkit.errors import DataError

__all__ = [
    "CrossSpectra",
    "coherence",
    "conditioned_spectra",
    "cross_spectral_matrix",
    "multiple_coherence",
    "partial_coherence",
    "regression_frf",
]

Detrend = Literal["constant", "linear", False]


@dataclass(frozen=True)
class CrossSpectra:
    """Welch estimate of the cross-spectral matrix of ``n`` signals.

    Attributes
    ----------
    freqs : (n_f,) frequencies, cycles per time unit.
    S : (n, n, n_f) cross-spectral densities, ``S[a, b] = E[X_a* X_b]``.
    n_averages : number of segments averaged (over every record segment).
    nperseg : segment length in samples.
    enbw : equivalent noise bandwidth of the window, in bins (1.5 for Hann).
    segments : (n_avg, n, n_f) windowed FFTs, kept for the regression statistics.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).standard_normal((3, 4096))
    >>> x[1] += x[0]
    >>> x[2] = x[1] + 0.1 * x[2]
    >>> cs = cross_spectral_matrix(x, fs=1.0, nperseg=256)
    >>> cs.S.shape, cs.n_averages
    ((3, 3, 129), 31)
    """

    freqs: np.ndarray
    S: np.ndarray
    n_averages: int
    nperseg: int
    enbw: float
    segments: np.ndarray

    @property
    def omega(self) -> np.ndarray:
        """Angular frequencies, rad per time unit."""
        return 2 * np.pi * self.freqs


def _segment_ffts(rec: np.ndarray, win: np.ndarray, step: int, detrend: Detrend):
    """The FFTs of one record's windowed Welch segments, (n_seg, n, n_f); None when the
    record is shorter than one segment."""
    nperseg = win.size
    if rec.shape[1] < nperseg:
        return None
    starts = np.arange(0, rec.shape[1] - nperseg + 1, step)
    idx = starts[:, None] + np.arange(nperseg)
    seg = rec[:, idx].transpose(1, 0, 2)  # (n_seg, n, nperseg)
    if detrend:
        from scipy import signal  # a second of start-up: only the spectral path pays it

        seg = signal.detrend(seg, axis=-1, type=detrend)
    return np.fft.rfft(seg * win, axis=-1)


def cross_spectral_matrix(
    x: np.ndarray | list[np.ndarray],
    fs: float,
    nperseg: int,
    noverlap: int | None = None,
    window: str = "hann",
    detrend: Detrend = "linear",
) -> CrossSpectra:
    """Welch cross-spectral matrix of every pair of rows of ``x``, one FFT pass.

    Parameters
    ----------
    x : (n, n_samples) array, or a list of such arrays
        The signals. A list holds record segments (split at gaps): each is cut into
        Welch segments and all of them are averaged together; nothing is joined across.
    fs : float
        Sampling frequency, samples per time unit.
    nperseg, noverlap : int
        Welch segment length and overlap in samples (default ``nperseg // 2``).
    window : str
        Window name for `scipy.signal.get_window` (each segment detrended first by
        ``detrend``: "constant", "linear" or False).

    Returns
    -------
    CrossSpectra
        Densities scaled like ``scipy.signal.csd(..., scaling="density")`` (one-sided).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).standard_normal((3, 4096))
    >>> cs = cross_spectral_matrix(x, fs=1.0, nperseg=256)
    >>> cs.S.shape, round(float(cs.omega[-1]), 4)
    ((3, 3, 129), 3.1416)
    """
    records = [
        np.atleast_2d(np.asarray(r, dtype=float)) for r in (x if isinstance(x, list) else [x])
    ]
    noverlap = nperseg // 2 if noverlap is None else noverlap
    if not 0 <= noverlap < nperseg:
        raise DataError(f"{noverlap=} must be at least 0 and less than {nperseg=}")
    from scipy import signal  # a second of start-up: only the spectral path pays it

    win = signal.get_window(window, nperseg)
    scale = 1.0 / (fs * np.sum(win**2))
    chunks = [_segment_ffts(rec, win, nperseg - noverlap, detrend) for rec in records]
    chunks = [c for c in chunks if c is not None]
    if not chunks:
        longest = max(r.shape[1] for r in records)
        raise DataError(
            f"too little data: the longest segment has {longest} samples, "
            f"one spectral segment needs {nperseg}"
        )
    F = np.concatenate(chunks, axis=0)
    S = np.einsum("saf,sbf->abf", F.conj(), F) * (scale / F.shape[0])
    # one-sided density: double all but DC (and Nyquist for even nperseg)
    S[..., 1 : None if nperseg % 2 else -1] *= 2.0
    freqs = np.fft.rfftfreq(nperseg, d=1.0 / fs)
    enbw = nperseg * np.sum(win**2) / np.sum(win) ** 2
    return CrossSpectra(freqs, S, F.shape[0], nperseg, float(enbw), F)


def coherence(S: np.ndarray, a: int, b: int) -> np.ndarray:
    """Magnitude-squared coherence |S_ab|² / (S_aa S_bb).

    Returns
    -------
    (n_f,) array
        The coherence in [0, 1]; 0 where a spectrum is zero.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).standard_normal((3, 4096))
    >>> x[1] += x[0]
    >>> x[2] = x[1] + 0.1 * x[2]
    >>> cs = cross_spectral_matrix(x, fs=1.0, nperseg=256)
    >>> bool(np.all(coherence(cs.S, 0, 0) > 1 - 1e-12))
    True
    """
    den = S[a, a].real * S[b, b].real
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, np.abs(S[a, b]) ** 2 / den, 0.0)


def conditioned_spectra(S: np.ndarray, keep: list[int], given: list[int]) -> np.ndarray:
    """Partial cross-spectral matrix of ``keep`` given ``given`` (paper eq. 13–16).

    ``S_{kk|z} = S_kk − S_kz S_zz⁻¹ S_zk`` per frequency: eq. 16 with a vector z, the CSD
    of the residuals of eq. 13 after the optimal (two-sided) filters of eq. 15.

    Returns
    -------
    (len(keep), len(keep), n_f) array
        The conditioned cross-spectral matrix.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).standard_normal((3, 4096))
    >>> x[1] += x[0]
    >>> x[2] = x[1] + 0.1 * x[2]
    >>> cs = cross_spectral_matrix(x, fs=1.0, nperseg=256)
    >>> conditioned_spectra(cs.S, [1, 2], [0]).shape
    (2, 2, 129)
    """
    Skk = S[np.ix_(keep, keep)].transpose(2, 0, 1)
    if not given:
        return Skk.transpose(1, 2, 0)
    Skz = S[np.ix_(keep, given)].transpose(2, 0, 1)
    Szz = S[np.ix_(given, given)].transpose(2, 0, 1)
    Szk = S[np.ix_(given, keep)].transpose(2, 0, 1)
    out = Skk - Skz @ np.linalg.solve(Szz, Szk)
    return out.transpose(1, 2, 0)


def partial_coherence(S: np.ndarray, a: int, b: int, given: list[int]) -> np.ndarray:
    """Partial coherence of a and b given ``given``: coherence of the conditioned spectra.

    Returns
    -------
    (n_f,) array
        The partial coherence in [0, 1].

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).standard_normal((3, 4096))
    >>> x[1] += x[0]
    >>> x[2] = x[1] + 0.1 * x[2]
    >>> cs = cross_spectral_matrix(x, fs=1.0, nperseg=256)
    >>> float(np.median(partial_coherence(cs.S, 1, 2, [0]))) > 0.9
    True
    """
    return coherence(conditioned_spectra(S, [a, b], given), 0, 1)


def multiple_coherence(S: np.ndarray, inputs: list[int], output: int) -> np.ndarray:
    """γ²_{y:X} = s_Xyᴴ S_XX⁻¹ s_Xy / S_yy: share of the output's power the inputs explain.

    Returns
    -------
    (n_f,) array
        The multiple coherence in [0, 1].

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).standard_normal((3, 4096))
    >>> x[1] += x[0]
    >>> x[2] = x[1] + 0.1 * x[2]
    >>> cs = cross_spectral_matrix(x, fs=1.0, nperseg=256)
    >>> float(np.median(multiple_coherence(cs.S, [0, 1], 2))) > 0.9
    True
    """
    Sxx = S[np.ix_(inputs, inputs)].transpose(2, 0, 1)
    sxy = S[inputs, output].T[..., None]
    syy = S[output, output].real
    num = np.real(np.swapaxes(sxy.conj(), -1, -2) @ np.linalg.solve(Sxx, sxy))[..., 0, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(syy > 0, np.clip(num / syy, 0.0, 1.0), 0.0)


@dataclass(frozen=True)
class FRFEstimate:
    """Multi-input frequency-response estimate ``H`` (n_f, n_in) and its standard errors.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).standard_normal((2, 4096))
    >>> x[1] = 2.0 * x[0] + 0.01 * x[1]
    >>> frf = regression_frf(cross_spectral_matrix(x, 1.0, 256), [0], 1)
    >>> frf.H.shape, bool(np.allclose(frf.H[1:], 2.0, rtol=1e-2))
    ((129, 1), True)
    """

    H: np.ndarray
    stderr: np.ndarray
    residual: np.ndarray
    dof: int


def _two_stage(Z: np.ndarray, X: np.ndarray, y: np.ndarray, rcond: float):
    """The instrumented estimate of `regression_frf` (instruments ``Z`` (n_f, n_seg, n_r)):
    H, the residual power, the variance of each entry and the degrees of freedom."""
    n_seg, n_in = X.shape[1], X.shape[2]
    ZX = np.swapaxes(Z.conj(), 1, 2) @ X
    Zy = np.swapaxes(Z.conj(), 1, 2) @ y
    ZZ = np.swapaxes(Z.conj(), 1, 2) @ Z
    # two-stage least squares: W = (ZX)ᴴ ZZ⁻¹ (ZX)
    W = np.swapaxes(ZX.conj(), 1, 2) @ np.linalg.solve(ZZ, ZX)
    v = np.swapaxes(ZX.conj(), 1, 2) @ np.linalg.solve(ZZ, Zy)
    scale = np.max(np.abs(W), axis=(1, 2), keepdims=True)
    scale = np.where(scale > 0, scale, 1.0)
    H = _solve(W / scale, v / scale, rcond)
    resid = y - X @ H
    dof = max(n_seg - n_in, 1)
    sigma2 = np.sum(np.abs(resid) ** 2, axis=(1, 2)) / dof
    var = sigma2[:, None] * np.real(np.einsum("fjj->fj", _pinv(W / scale, rcond))) / scale[:, 0]
    return H, sigma2, var, dof


def regression_frf(
    spectra: CrossSpectra,
    inputs: list[int],
    output: int,
    instruments: list[int] | None = None,
    rcond: float = 1e-12,
) -> FRFEstimate:
    """Multi-input FRF ``H = S_XX⁻¹ s_Xy`` per frequency, or its instrumented form.

    With ``instruments`` R the estimate is ``H = (S_RX)⁻¹ s_Ry`` (least squares when there are
    more instruments than inputs), unbiased when noise on y feeds back into X.

    The standard error of each entry is that of complex least squares over the segments:
    Var(Ĥ_j) = σ²·[(Σ XᴴX)⁻¹]_jj with σ² the residual power per segment; no window factor
    (the equivalent-noise bandwidth widens a bin, not the variance of its estimate). Each
    entry equals the PCSD ratio of eq. 17 (Schur complement).

    Returns
    -------
    FRFEstimate
        ``H`` (n_f, n_in), its standard errors, the residual power and degrees of freedom.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).standard_normal((2, 4096))
    >>> x[1] = 2.0 * x[0] + 0.01 * x[1]
    >>> frf = regression_frf(cross_spectral_matrix(x, 1.0, 256), [0], 1)
    >>> round(float(np.median(frf.H.real)), 3)
    2.0
    """
    F = spectra.segments  # (n_seg, n_sig, n_f)
    X = F[:, inputs, :].transpose(2, 0, 1)  # (n_f, n_seg, n_in)
    y = F[:, output, :].T[..., None]  # (n_f, n_seg, 1)
    n_seg, n_in = X.shape[1], X.shape[2]
    if instruments is None:
        A = np.swapaxes(X.conj(), 1, 2) @ X
        b = np.swapaxes(X.conj(), 1, 2) @ y
        scale = np.max(np.abs(A), axis=(1, 2), keepdims=True)
        scale = np.where(scale > 0, scale, 1.0)
        An = A / scale
        H = _solve(An, b / scale, rcond)
        resid = y - X @ H
        dof = max(n_seg - n_in, 1)
        sigma2 = np.sum(np.abs(resid) ** 2, axis=(1, 2)) / dof
        inv_diag = np.real(np.einsum("fjj->fj", _pinv(An, rcond))) / scale[:, 0]
        var = sigma2[:, None] * inv_diag
    else:
        H, sigma2, var, dof = _two_stage(F[:, instruments, :].transpose(2, 0, 1), X, y, rcond)
    stderr = np.sqrt(np.maximum(var, 0.0))
    return FRFEstimate(H=H[..., 0], stderr=stderr, residual=sigma2, dof=dof)


def _solve(A: np.ndarray, b: np.ndarray, rcond: float) -> np.ndarray:
    try:
        return np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return _pinv(A, rcond) @ b


def _pinv(A: np.ndarray, rcond: float) -> np.ndarray:
    return np.linalg.pinv(A, rcond=rcond, hermitian=True)
