"""Plant-model ratio for MIMO systems with partial cross-spectral decoupling (paper §5).

For CV row i the model is run on the **recorded** MVs, giving the per-channel outputs
ŷ_ij = Ĝ_ij u_j (paper eq. 10), and y_i = Σ_j Π_ij ŷ_ij + d_i. The decoupled ratio of
eq. 17, with Z = {ŷ_ik, k ≠ j}, equals the j-th entry of the multi-input estimate

    Π_i(ω) = S_XX(ω)⁻¹ s_Xy(ω),   X = [ŷ_i1 … ŷ_in]

(Schur complement; SPEC §5), computed here for all j at once. With set-points recorded, the
instrumented form Π_i = (S_RX)⁻¹ s_Ry stays unbiased when measurement noise on y feeds back
into u through the controller.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Literal, get_args

import numpy as np

from mpmkit.data import Record
from mpmkit.detection._fit import (
    ChannelFit,
    Tolerances,
    fit_channel,
    inconclusive_fit,
    withhold,
)
from mpmkit.detection._spectral import (
    cross_spectral_matrix,
    multiple_coherence,
    partial_coherence,
    regression_frf,
)
from mpmkit.errors import DataError
from mpmkit.models import ProcessModel

__all__ = ["PMRResult", "PMRSettings", "estimate_pmr"]

Estimator = Literal["auto", "direct", "setpoint"]


class MismatchWarning(UserWarning):
    """Data that limit the diagnosis (an MV that never moves, a short record, …)."""


@dataclass(frozen=True)
class PMRSettings:
    """Settings of the PMR estimator and its verdicts.

    Parameters
    ----------
    nperseg : int, optional
        Welch segment length in samples. Default: the largest power of two giving at least
        8 segments with 50 % overlap, between 256 and 16384.
    estimator : {"auto", "direct", "setpoint"}
        ``direct``: Π_i = S_XX⁻¹ s_Xy (eq. 17). ``setpoint``: instrumented by the recorded
        set-points. ``auto``: ``setpoint`` when the record has at least as many moving
        set-points as the row has channels, else ``direct``.
    coherence_min : float
        The coherent band of a row: frequencies where the multiple coherence of y_i with
        [ŷ_i1 … ŷ_in] is at least this.
    max_frequency : float
        Highest frequency used, as a fraction of Nyquist.
    warmup : float, optional
        Time (model unit) dropped from the start, where the model run from rest on the
        recorded MVs has not forgotten its initial state. Default: 0 for records that
        start at rest (simulator output), else 3 × the slowest finite model time constant,
        at most 10 % of the record.
    stationarity_factor : float
        A channel whose model output holds, in the median frequency bin, more than this
        many times the stationary share H_n/n of its power in one of the n Welch segments
        is not broadband-excited (a step test): its verdicts are withheld as
        ``inconclusive``.
    tolerances : Tolerances
        Practical tolerances and confidence level of the verdicts.
    """

    nperseg: int | None = None
    estimator: Estimator = "auto"
    coherence_min: float = 0.5
    max_frequency: float = 0.9
    warmup: float | None = None
    stationarity_factor: float = 1.8
    tolerances: Tolerances = field(default_factory=Tolerances)

    def __post_init__(self) -> None:
        if self.estimator not in get_args(Estimator):
            raise DataError(f"estimator={self.estimator!r} is not one of {get_args(Estimator)}")
        if self.nperseg is not None and self.nperseg < 16:
            raise DataError(f"nperseg={self.nperseg} is too short (at least 16)")
        if not 0 <= self.coherence_min < 1:
            raise DataError(f"coherence_min={self.coherence_min} must be in [0, 1)")
        if not 0 < self.max_frequency <= 1:
            raise DataError(f"max_frequency={self.max_frequency} must be in (0, 1]")


def _default_nperseg(n: int) -> int:
    # 8 segments with 50 % overlap need n >= 4.5 nperseg
    p = 2 ** math.floor(math.log2(max(n / 4.5, 1)))
    return int(min(max(p, 256), 16384))


@dataclass(frozen=True)
class PMRResult:
    """Estimated plant-model ratios of every channel, their bands and verdicts.

    Arrays follow one convention: (n_out, n_in, n_freq), never squeezed.

    Attributes
    ----------
    model : the controller's model.
    omega : (n_f,) angular frequencies, rad per model time unit.
    Pi : (n_out, n_in, n_f) complex ratio estimates Π̂_ij(ω) (NaN where no element).
    stderr : (n_out, n_in, n_f) standard errors of Π̂ (complex magnitude).
    coherent : (n_out, n_f) the band each row calls coherent.
    multiple_coherence : (n_out, n_f) γ² of y_i with its channel outputs.
    partial_coherence : (n_out, n_in, n_f) of y_i and ŷ_ij given the other ŷ_ik.
    fits : n_out × n_in tuple of `ChannelFit` (None where no element).
    """

    model: ProcessModel
    omega: np.ndarray
    Pi: np.ndarray
    stderr: np.ndarray
    coherent: np.ndarray
    multiple_coherence: np.ndarray
    partial_coherence: np.ndarray
    fits: tuple[tuple[ChannelFit | None, ...], ...]
    settings: PMRSettings
    estimator: str
    n_averages: int
    nperseg: int
    n_samples: int
    warnings: tuple[str, ...] = ()
    method: str = "pmr"

    # -- derived curves ------------------------------------------------------------------
    @property
    def magnitude(self) -> np.ndarray:
        """M(ω) = |Π̂(ω)| (paper eq. 8)."""
        return np.abs(self.Pi)

    @property
    def phase(self) -> np.ndarray:
        """ΔP(ω) = arg Π̂(ω), rad, unwrapped along frequency (paper eq. 8)."""
        return np.unwrap(np.angle(self.Pi), axis=-1)

    def bands(self) -> dict[str, np.ndarray]:
        """Confidence bands of M and ΔP at the result's confidence level."""
        z = self.settings.tolerances.z
        M = self.magnitude
        dM = z * self.stderr
        with np.errstate(divide="ignore", invalid="ignore"):
            dP = np.arcsin(np.clip(z * self.stderr / M, 0.0, 1.0))
        P = self.phase
        return {"M_low": M - dM, "M_high": M + dM, "P_low": P - dP, "P_high": P + dP}

    # -- tables ----------------------------------------------------------------------------
    def channels(self) -> list[dict]:
        """One JSON-ready dict per channel of the model (SPEC §8 vocabulary)."""
        out = []
        for i, yv in enumerate(self.model.outputs):
            for j, uv in enumerate(self.model.inputs):
                fit = self.fits[i][j]
                if fit is None:
                    continue
                out.append(
                    {
                        "output": yv.name,
                        "input": uv.name,
                        "mismatch": fit.mismatch,
                        "integrating": fit.integrating,
                        "gain": fit.gain.to_dict("ratio"),
                        "dynamics": fit.dynamics.to_dict(
                            "plant_pole" if fit.integrating else "time_constant_ratio"
                        ),
                        "delay": fit.delay.to_dict("difference"),
                        "fit": {
                            "high_frequency_gain_ratio": _finite(fit.rho),
                            "plant_pole": _finite(fit.alpha_p),
                            "chi2_per_dof": _finite(fit.chi2_dof),
                            "n_frequencies": fit.n_points,
                        },
                        **({"reason": fit.reason} if fit.reason else {}),
                    }
                )
        return out

    def to_dict(self) -> dict:
        t = self.settings.tolerances
        return {
            "method": self.method,
            "estimator": self.estimator,
            "model": self.model.name,
            "time_unit": self.model.time_unit,
            "sample_time": self.model.sample_time,
            "n_samples": self.n_samples,
            "nperseg": self.nperseg,
            "n_averages": self.n_averages,
            "confidence": t.confidence,
            "tolerances": {
                "gain_ratio": t.gain,
                "time_constant_ratio": t.time_constant,
                "delay_samples": t.delay_samples,
            },
            "warnings": list(self.warnings),
            "channels": self.channels(),
        }

    def to_pandas(self):
        """One row per channel: verdicts, estimates and interval bounds."""
        import pandas as pd

        rows = []
        for c in self.channels():
            row = {"output": c["output"], "input": c["input"], "mismatch": c["mismatch"]}
            for part in ("gain", "dynamics", "delay"):
                d = c[part]
                (key,) = [k for k in d if k not in ("verdict", "ci")]
                row[f"{part}"] = d["verdict"]
                row[f"{part}_{key}"] = d[key]
                row[f"{part}_ci_low"], row[f"{part}_ci_high"] = d["ci"]
            rows.append(row)
        return pd.DataFrame(rows)

    def summary(self):
        from mpmkit.detection._summary import pmr_summary

        return pmr_summary(self)

    def plot(self, kind: Literal["magnitude", "phase"] = "magnitude", truth=None):
        """3 × 3 grid of M(ω) or ΔP(ω) with bands (paper Figs 4–5); returns the Figure.

        ``truth``: optional (n_out, n_in, n_f) analytic Π(ω) at ``omega`` to overlay.
        """
        from mpmkit.detection._plots import plot_pmr

        return plot_pmr(self, kind=kind, truth=truth)


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _check_sampling(record: Record) -> None:
    t = record.time
    ts = record.model.sample_time
    where = record.meta.get("source", "record")
    if t.size < 2:
        raise DataError(f"{where}: fewer than 2 samples")
    for seg in record.segment_slices():
        dt = np.diff(t[seg])
        bad = np.flatnonzero(np.abs(dt - ts) > 1e-6 * ts + 1e-9 * abs(t).max())
        if bad.size:
            k = bad[0] + (seg.start or 0)
            raise DataError(
                f"{where}: sample interval {dt[bad[0]]:.6g} {record.model.time_unit} at row "
                f"{k + 2} differs from the model's sample time {ts:.6g} "
                f"{record.model.time_unit}"
            )
    for name, arr in (("MV", record.u), ("CV", record.y)):
        if not np.all(np.isfinite(arr)):
            r, c = np.argwhere(~np.isfinite(arr))[0]
            names = record.model.input_names if name == "MV" else record.model.output_names
            raise DataError(f"{where}: non-finite {names[c]} at row {r + 1}")


def estimate_pmr(record: Record, settings: PMRSettings | None = None) -> PMRResult:
    """Estimate Π̂_ij(ω) for every channel from closed-loop data and diagnose each channel.

    Parameters
    ----------
    record : Record
        Recorded MVs, CVs (and set-points) with the controller's model.
    settings : PMRSettings, optional
        Estimator settings and verdict tolerances.

    Returns
    -------
    PMRResult
        Ratios with standard errors, coherences, the coherent band of each row, and for
        each channel the fitted (K_p/K_m, τ_p/τ_m, θ_p − θ_m) with Table 2 verdicts.
    """
    settings = settings or PMRSettings()
    model = record.model
    _check_sampling(record)
    ts = model.sample_time
    n_out, n_in = model.G.shape
    notes: list[str] = []

    warmup = settings.warmup
    if warmup is None:
        simulated = record.meta.get("generator", "").startswith("mpmkit")
        if record.meta.get("initial_state") == "rest" or simulated:
            warmup = 0.0
        else:
            taus = [e.time_constant for _, _, e in model.G if e is not None and e.alpha > 0]
            finite = [t for t in taus if t * 10 < record.n_samples * ts]
            warmup = min(3 * max(finite, default=0.0), 0.1 * record.n_samples * ts)
    k0 = round(warmup / ts)

    # per gap-free segment: the model run from rest on the recorded MVs (eq. 10), the
    # warm-up dropped; spectra are averaged over all segments, never joined across a gap
    du, dy = record.du, record.dy
    dr = record.dr
    parts = []
    for seg in record.segment_slices():
        yh = model.G.channel_outputs(du[seg], ts)[..., k0:]  # (n_out, n_in, n_seg)
        rows = [yh.reshape(n_out * n_in, -1), dy[seg][k0:].T]
        if dr is not None:
            rows.append(dr[seg][k0:].T)
        if rows[1].shape[1] > 0:
            parts.append(np.vstack(rows))
    n = sum(p.shape[1] for p in parts)
    longest = max((p.shape[1] for p in parts), default=0)
    nperseg = settings.nperseg or _default_nperseg(longest)
    if n < 2 * nperseg or longest < nperseg:
        raise DataError(
            f"too little data for PMR: {n} samples after a warm-up of {k0} per segment "
            f"(longest segment {longest}); need at least {2 * nperseg} in segments of "
            f"{nperseg} or more"
        )
    if len(parts) > 1:
        short = sum(p.shape[1] < nperseg for p in parts)
        if short:
            notes.append(f"{short} of {len(parts)} segments are shorter than {nperseg} samples")

    # which MVs move at all
    used = np.hstack([p for p in parts if p.shape[1] >= nperseg])
    still = [
        j
        for j, v in enumerate(model.inputs)
        if np.std(np.concatenate([record.u[s][k0:, j] for s in record.segment_slices()]))
        <= 1e-9 * v.range
    ]
    for j in still:
        notes.append(f"MV {model.inputs[j].name} never moves: its channels are inconclusive")
    i_y0 = n_out * n_in
    moving_r: list[int] = []
    if dr is not None:
        moving_r = [
            i
            for i in range(n_out)
            if np.std(used[i_y0 + n_out + i]) > 1e-9 * model.outputs[i].range
        ]
    keep = list(range(i_y0 + n_out)) + [i_y0 + n_out + i for i in moving_r]
    sig = [p[keep] for p in parts]
    spectra = cross_spectral_matrix(sig, fs=1.0 / ts, nperseg=nperseg)
    omega = spectra.omega
    i_y = n_out * n_in
    i_r = list(range(i_y + n_out, i_y + n_out + len(moving_r)))

    # PMR needs broadband, stationary excitation (paper §5.3, item 1). For stationary
    # signals the largest of n segment periodograms holds on average H_n / n of a bin's
    # power (H_n the harmonic number); a single step puts most of it in one segment.
    pw = np.abs(spectra.segments[:, :, 1:]) ** 2  # (n_seg, n_signals, n_f − 1)
    tot = pw.sum(axis=0)
    share = np.median(np.where(tot > 0, pw.max(axis=0) / np.where(tot > 0, tot, 1.0), 0.0), axis=1)
    n_avg = spectra.n_averages
    share_expected = sum(1.0 / k for k in range(1, n_avg + 1)) / n_avg
    share_limit = settings.stationarity_factor * share_expected

    nf = omega.size
    Pi = np.full((n_out, n_in, nf), np.nan + 0j)
    se = np.full((n_out, n_in, nf), np.nan)
    pcoh = np.full((n_out, n_in, nf), np.nan)
    mcoh = np.zeros((n_out, nf))
    coherent = np.zeros((n_out, nf), dtype=bool)
    fits: list[list[ChannelFit | None]] = []
    used_estimators = set()
    nyq = math.pi / ts
    for i in range(n_out):
        cols = [j for j in range(n_in) if model.G[i, j] is not None and j not in still]
        idx = [i * n_in + j for j in cols]
        row_fits: list[ChannelFit | None] = [None] * n_in
        if not cols:
            for j in range(n_in):
                if model.G[i, j] is not None:
                    row_fits[j] = inconclusive_fit(False, "MV never moves")
            fits.append(row_fits)
            continue
        est = settings.estimator
        if est == "auto":
            est = "setpoint" if len(i_r) >= len(cols) else "direct"
        if est == "setpoint" and len(i_r) < len(cols):
            raise DataError(
                f"estimator 'setpoint' needs at least {len(cols)} moving set-points for row "
                f"{model.outputs[i].name}; the record has {len(i_r)}"
            )
        used_estimators.add(est)
        frf = regression_frf(spectra, idx, i_y + i, instruments=i_r if est == "setpoint" else None)
        mc = multiple_coherence(spectra.S, idx, i_y + i)
        mcoh[i] = mc
        band = (
            (omega > 0) & (omega <= settings.max_frequency * nyq) & (mc >= settings.coherence_min)
        )
        coherent[i] = band
        for c, j in enumerate(cols):
            Pi[i, j] = frf.H[:, c]
            # a numerical floor: noise-free data give errors at rounding level
            se[i, j] = np.maximum(frf.stderr[:, c], 1e-9 * np.abs(frf.H[:, c]))
            others = [k for k in idx if k != idx[c]]
            pcoh[i, j] = partial_coherence(spectra.S, idx[c], i_y + i, others)
            row_fits[j] = fit_channel(
                model.G[i, j],
                omega[band],
                Pi[i, j, band],
                se[i, j, band],
                ts,
                settings.tolerances,
                omega_min=float(omega[1]),
            )
        for c, j in enumerate(cols):
            if share[idx[c]] > share_limit:
                row_fits[j] = withhold(
                    row_fits[j],
                    f"excitation not stationary: one of {n_avg} segments holds "
                    f"{share[idx[c]]:.0%} of the power of ŷ_{model.outputs[i].name},"
                    f"{model.inputs[j].name} (stationary: {share_expected:.0%}); PMR needs "
                    "broadband excitation such as set-point dither",
                )
        for j in still:
            if model.G[i, j] is not None:
                row_fits[j] = inconclusive_fit(False, "MV never moves")
        if band.sum() < 4:
            notes.append(
                f"row {model.outputs[i].name}: only {int(band.sum())} coherent frequencies "
                f"(multiple coherence ≥ {settings.coherence_min})"
            )
        fits.append(row_fits)

    for note in notes:
        warnings.warn(note, MismatchWarning, stacklevel=2)
    return PMRResult(
        model=model,
        omega=omega,
        Pi=Pi,
        stderr=se,
        coherent=coherent,
        multiple_coherence=mcoh,
        partial_coherence=pcoh,
        fits=tuple(tuple(r) for r in fits),
        settings=settings,
        estimator="+".join(sorted(used_estimators)) or "none",
        n_averages=spectra.n_averages,
        nperseg=nperseg,
        n_samples=n,
        warnings=tuple(notes),
    )
