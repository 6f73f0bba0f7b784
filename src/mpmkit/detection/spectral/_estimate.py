"""Stage 2 in the frequency domain: Welch cross-spectra, the ratio estimate of each row over its
coherent band (paper eq. 17, or instrumented by the set-points), a fit, a judgement and the
gates per channel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpmkit.detection._gates import Evidence, apply_gates
from mpmkit.detection._prepare import Prepared, row_columns, still_fits
from mpmkit.detection._result import PMRResult, PMRSettings
from mpmkit.detection._verdicts import ChannelFit, judge
from mpmkit.detection.spectral._core import (
    CrossSpectra,
    cross_spectral_matrix,
    multiple_coherence,
    partial_coherence,
    regression_frf,
)
from mpmkit.detection.spectral._fit import estimate_channel
from mpmkit.errors import DataError

__all__ = ["estimate_spectral"]


def _default_nperseg(n: int) -> int:
    # 8 segments with 50 % overlap need n >= 4.5 nperseg
    p = 2 ** math.floor(math.log2(max(n / 4.5, 1)))
    return int(min(max(p, 256), 16384))


# -- the spectral estimate ---------------------------------------------------------------
@dataclass(frozen=True)
class _Signals:
    """Where each signal sits in the stack fed to the cross-spectral matrix.

    Rows: ŷ_ij for every (i, j) (i-major), then y_i, then the moving set-points.
    """

    n_out: int
    n_in: int
    moving_r: tuple[int, ...]

    def yhat(self, i: int, j: int) -> int:
        return i * self.n_in + j

    def y(self, i: int) -> int:
        return self.n_out * self.n_in + i

    @property
    def r(self) -> list[int]:
        base = self.n_out * self.n_in + self.n_out
        return list(range(base, base + len(self.moving_r)))


def _spectral_stack(prep: Prepared) -> tuple[list[np.ndarray], _Signals]:
    """Per segment: the model run from rest on the recorded MVs (eq. 10), y and the moving r."""
    model, rec = prep.model, prep.record
    n_out, n_in = model.G.shape
    ts, k0 = model.sample_time, prep.skip
    dr = rec.dr
    moving_r: list[int] = []
    if dr is not None:
        r_all = np.concatenate([dr[s][k0:] for s in prep.segments])
        moving_r = [i for i in range(n_out) if model.outputs[i].moves(r_all[:, i])]
    parts = []
    for seg in prep.segments:
        yh = model.G.channel_outputs(rec.du[seg], ts)[..., k0:]  # (n_out, n_in, n_seg)
        rows = [yh.reshape(n_out * n_in, -1), rec.dy[seg][k0:].T]
        if moving_r:
            rows.append(dr[seg][k0:][:, moving_r].T)
        parts.append(np.vstack(rows))
    return parts, _Signals(n_out, n_in, tuple(moving_r))


def _stationary_share(spectra, settings: PMRSettings) -> tuple[np.ndarray, float, float]:
    """Median per-bin largest-segment power share of each signal, its stationary value, limit.

    PMR needs broadband, stationary excitation (paper §5.3, item 1). For stationary signals
    the largest of n segment periodograms holds on average H_n / n of a bin's power (H_n
    the harmonic number); a single step puts most of it in one segment.
    """
    pw = np.abs(spectra.segments[:, :, 1:]) ** 2  # (n_seg, n_signals, n_f − 1)
    tot = pw.sum(axis=0)
    share = np.median(np.where(tot > 0, pw.max(axis=0) / np.where(tot > 0, tot, 1.0), 0.0), axis=1)
    n_avg = spectra.n_averages
    expected = sum(1.0 / k for k in range(1, n_avg + 1)) / n_avg
    return share, expected, settings.stationarity_factor * expected


@dataclass(frozen=True)
class _Run:
    """One spectral estimate in progress: the record, its settings, the cross-spectra and
    the stack's layout, the arrays each row fills (``out``) and the notes."""

    prep: Prepared
    settings: PMRSettings
    spectra: CrossSpectra
    sig: _Signals
    out: dict
    notes: list[str]


def _spectra(prep: Prepared, settings: PMRSettings, notes: list[str]):
    """The Welch cross-spectral matrix of the stack, its layout and the segment length."""
    parts, sig = _spectral_stack(prep)
    n, longest = prep.n_cost, prep.longest
    nperseg = settings.nperseg or _default_nperseg(longest)
    if n < 2 * nperseg or longest < nperseg:
        raise DataError(
            f"too little data for PMR: {n} samples after a warm-up of {prep.skip} per "
            f"segment (longest segment {longest}); need at least {2 * nperseg} in segments "
            f"of {nperseg} or more"
        )
    short = sum(p.shape[1] < nperseg for p in parts)
    if len(parts) > 1 and short:
        notes.append(f"{short} of {len(parts)} segments are shorter than {nperseg} samples")
    spectra = cross_spectral_matrix(parts, fs=1.0 / prep.model.sample_time, nperseg=nperseg)
    return spectra, sig, nperseg


def estimate_spectral(prep: Prepared, settings: PMRSettings) -> PMRResult:
    """Stage 2 (spectral): Welch cross-spectra, per-row ratio estimate, fit per channel.

    Returns
    -------
    PMRResult
        Π̂(ω) with standard errors and coherences on the Welch grid, the coherent band of
        each row, and per channel the judged and gated fit.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.detection._prepare import PMRSettings, prepare_record
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=24, seed=0)
    >>> settings = PMRSettings(estimator="direct")
    >>> result = estimate_spectral(prepare_record(record, settings), settings)
    >>> result.estimator, result.Pi.shape[:2]
    ('direct', (2, 2))
    """
    model = prep.model
    n_out, n_in = model.G.shape
    notes = list(prep.notes)
    spectra, sig, nperseg = _spectra(prep, settings, notes)
    stationarity = _stationary_share(spectra, settings)
    nf = spectra.omega.size
    out = {
        "Pi": np.full((n_out, n_in, nf), np.nan + 0j),
        "se": np.full((n_out, n_in, nf), np.nan),
        "pcoh": np.full((n_out, n_in, nf), np.nan),
        "mcoh": np.zeros((n_out, nf)),
        "coherent": np.zeros((n_out, nf), dtype=bool),
    }
    run = _Run(prep, settings, spectra, sig, out, notes)
    fits, used = [], set()
    for i in range(n_out):
        row_fits: list[ChannelFit | None] = [None] * n_in
        cols = row_columns(prep, i)
        if cols:
            est = _row_estimator(settings, sig, cols, model, i)
            used.add(est)
            _judge_row(run, i, cols, est, stationarity, row_fits)
        still_fits(prep, i, row_fits)
        fits.append(row_fits)
    return PMRResult(
        model=model,
        omega=spectra.omega,
        Pi=out["Pi"],
        stderr=out["se"],
        coherent=out["coherent"],
        multiple_coherence=out["mcoh"],
        partial_coherence=out["pcoh"],
        fits=tuple(tuple(r) for r in fits),
        settings=settings,
        estimator="+".join(sorted(used)) or "none",
        n_averages=spectra.n_averages,
        nperseg=nperseg,
        n_samples=prep.n_cost,
        warnings=tuple(notes),
    )


def _judge_row(run: _Run, i: int, cols, est: str, stationarity, row_fits: list) -> None:
    """Row ``i``'s channels estimated, judged and passed through the gates."""
    model, tol = run.prep.model, run.settings.tolerances
    ts = model.sample_time
    estimates = _spectral_row(run, i, cols, est)
    direct = _direct(run, i, cols, est)
    for c, j in enumerate(cols):
        el = model.G[i, j]
        tol_c = tol.for_channel(model.outputs[i].name, model.inputs[j].name)
        ev = Evidence(
            el,
            tol_c,
            ts,
            True,
            direct=direct,
            nonstationary=_nonstationary(run, i, j, stationarity),
        )
        row_fits[j] = apply_gates(judge(el, estimates[c], tol_c, ts), ev)


def _direct(run: _Run, i: int, cols, est: str) -> str:
    """Why row ``i``'s verdicts rest on the direct estimate (eq. 17) when the spectral
    estimator fell back to it; empty when it did not (the notes say what the user asked)."""
    if est != "direct":
        return ""
    if run.settings.estimator in ("auto", "spectral"):
        run.notes.append(_fallback_reason(run.prep, run.sig, i, cols))
        return "direct spectral estimate (eq. 17)"
    if i == 0:
        run.notes.append(
            "the direct spectral estimate (eq. 17), as asked: in closed loop the "
            "noise fed back through the controller biases it, by an amount the data "
            "cannot bound; its verdicts hold for open-loop or noise-free data"
        )
    return ""


def _nonstationary(run: _Run, i: int, j: int, stationarity) -> str:
    """Why channel (i, j)'s excitation is not stationary; empty when it is."""
    share, expected, share_limit = stationarity
    k = run.sig.yhat(i, j)
    if not share[k] > share_limit:
        return ""
    model = run.prep.model
    return (
        f"excitation not stationary: one of {run.spectra.n_averages} segments "
        f"holds {share[k]:.0%} of the power of ŷ_{model.outputs[i].name},"
        f"{model.inputs[j].name} (stationary: {expected:.0%}); PMR needs "
        "broadband excitation such as set-point dither"
    )


def _fallback_reason(prep: Prepared, sig: _Signals, i: int, cols) -> str:
    """Why row ``i``'s spectral estimate fell back to the direct one, and what to do."""
    model, rec = prep.model, prep.record
    n_r, n_c = len(sig.moving_r), len(cols)
    recorded = 0 if rec.r is None else len(model.outputs)
    if recorded == 0:
        what = "the record has no set-point columns (<CV>_SP)"
    else:
        what = f"{n_r} of its {recorded} recorded set-point(s) move"
    return (
        f"row {model.outputs[i].name}: {what}, fewer than its {n_c} channels, so the spectral "
        "estimate is the direct one (eq. 17); feedback through the controller biases it by "
        "an amount these data cannot bound, and its verdicts are withheld. The time-domain "
        "estimator (the default, --estimator time) needs no set-points; the spectral one "
        f"needs at least {n_c} independently moving set-points"
    )


def _row_estimator(settings: PMRSettings, sig: _Signals, cols, model, i: int) -> str:
    est = settings.estimator
    n_r = len(sig.moving_r)
    if est in ("auto", "spectral"):
        est = "setpoint" if n_r >= len(cols) else "direct"
    if est == "setpoint" and n_r < len(cols):
        raise DataError(
            f"estimator 'setpoint' needs at least {len(cols)} moving set-points for row "
            f"{model.outputs[i].name}; the record has {n_r}"
        )
    return est


def _spectral_row(run: _Run, i: int, cols, est: str) -> list:
    """The ratio estimate of row i over its coherent band and the fit of each channel
    (a `ChannelEstimate` per column of ``cols``)."""
    prep, settings, spectra, sig, out = run.prep, run.settings, run.spectra, run.sig, run.out
    model = prep.model
    ts = model.sample_time
    omega = spectra.omega
    idx = [sig.yhat(i, j) for j in cols]
    frf = regression_frf(spectra, idx, sig.y(i), instruments=sig.r if est == "setpoint" else None)
    mc = multiple_coherence(spectra.S, idx, sig.y(i))
    out["mcoh"][i] = mc
    band = (omega > 0) & (omega <= settings.max_frequency * math.pi / ts)
    band &= mc >= settings.coherence_min
    if est == "setpoint":
        # weak instruments bias the two-stage estimate toward the closed-loop (direct)
        # one: keep the bins where the set-points explain every channel output well
        for k in idx:
            band &= multiple_coherence(spectra.S, sig.r, k) >= settings.coherence_min
    out["coherent"][i] = band
    estimates = []
    for c, j in enumerate(cols):
        out["Pi"][i, j] = frf.H[:, c]
        # a numerical floor: noise-free data give errors at rounding level
        out["se"][i, j] = np.maximum(frf.stderr[:, c], 1e-9 * np.abs(frf.H[:, c]))
        others = [k for k in idx if k != idx[c]]
        out["pcoh"][i, j] = partial_coherence(spectra.S, idx[c], sig.y(i), others)
        estimates.append(
            estimate_channel(
                model.G[i, j],
                omega[band],
                out["Pi"][i, j, band],
                out["se"][i, j, band],
                ts,
                settings.tolerances,
                omega_min=float(omega[1]),
                length=prep.n_cost * ts,
            )
        )
    if band.sum() < 4:
        run.notes.append(
            f"row {model.outputs[i].name}: only {int(band.sum())} coherent frequencies "
            f"(multiple coherence ≥ {settings.coherence_min})"
        )
    return estimates
