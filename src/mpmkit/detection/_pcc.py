"""Partial correlation analysis of model residuals and MVs (paper §4; Badwe et al. 2009).

For MV u_i and CV y_j, with model residual e_j = y_j − ŷ_j (paper eq. 3):

    ε_ui = u_i − G_ui ũ      (eq. 5–6)
    ε_ej = e_j − G_ej ũ      (eq. 7)

where ũ holds every MV but u_i and G_ui, G_ej are two-sided FIR filters over lags
−L … L fitted by least squares. A correlation of ε_ui with ε_ej at lags 0 … 50 samples
means the u_i → y_j channel is mismatched.

Two verdicts per channel: the paper's rule |mean over lags| > 0.01, and a significance
test, |mean| > z·σ with σ from Bartlett's formula for the variance of a cross-correlation
of two autocorrelated series under independence, Var r(k) ≈ (1/N) Σ_m r_uu(m) r_ee(m).
Residuals of step experiments are strongly autocorrelated, so ±2/√N (white noise) is far
too narrow for them; the mean over lags has a variance no larger than a single lag's.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from scipy.special import ndtri

from mpmkit._summary import Summary
from mpmkit.data import Record
from mpmkit.detection._partial import (
    bartlett_sd,
    lagged,
    partial_cross_correlation,
    residual,
    xcorr,
)
from mpmkit.errors import DataError, SettingsError
from mpmkit.limits import MAX_CONFIDENCE
from mpmkit.models import ProcessModel

__all__ = ["PCCResult", "PCCSettings", "partial_correlation", "partial_cross_correlation"]

MVSignal = Literal["measured", "setpoint"]
Prefilter = Literal["difference", "none"]
#: The closed-loop null: ``null(record, sigma, runs, seed)`` → ``runs`` records of the model
#: as its own plant in the record's loop, with white noise σ per CV
#: (`mpmkit.simulation.closed_loop_null`).
NullRuns = Callable[[Record, dict[str, float], int, int], Sequence[Record]]
_NO_NULL = "a simulator of the loop (partial_correlation's null=)"


@dataclass(frozen=True)
class PCCSettings:
    """Settings of the partial correlation analysis.

    Parameters
    ----------
    max_lag : int
        Largest lag of the correlation, samples (paper: 50).
    fir_lags : int
        The regressions on the other MVs use lags −fir_lags … fir_lags (two-sided FIR).
    mv_signal : {"measured", "setpoint"}
        ``measured``: the recorded MVs. ``setpoint``: their set-point-driven part û^r, the
        least-squares projection of each MV on lags 0 … ``setpoint_lags`` of every moving
        set-point (paper §4, for data with disturbances or noise). û^r needs at least as
        many independently moving set-points as there are MVs; with a single set-point step
        the MVs' set-point-driven parts are collinear.
    setpoint_lags : int
        Lags of the set-point projection, samples.
    prefilter : {"difference", "none"}
        ``difference`` (default) applies 1 − q⁻¹ to the MVs and the residuals alike before
        the regressions: residuals of integrating channels are ramps, and correlation
        analysis needs stationary signals; a common filter leaves the u → e relation
        (ΔG, paper eq. 3) unchanged.
    threshold : float
        The paper's empirical threshold on |mean partial correlation| (0.01).
    confidence : float
        Confidence level of the significance test.
    min_share_left : float
        An MV of which less than this share of its variance is left after partialling
        the other MVs cannot be told from them: its channels are ``inconclusive``.
    peak_min_lag : int
        The largest single-lag correlation is searched from this lag on: at lags 0 … 2
        the MVs carry the controller's reaction to the measurement noise (it moves u(t) on
        y(t); the difference prefilter and the two-sided partialling spread that by a
        sample or two), which on noisy null data reaches 0.4–0.9 at lag 0 and up to 1.4 ×
        the band at lag 2, and stays within it from lag 3.
    null_runs : int
        Closed-loop null runs the significance test is taken against (the ``null`` of
        `partial_correlation`, `mpmkit.simulation.closed_loop_null`; 0: against 0, with
        Bartlett's band alone, the paper's test). In closed loop the
        measurement noise feeds back into the MVs, and the two-sided partialling on the
        other MVs turns that into correlations a matched plant shows too: Wood–Berry's
        XB/R gave −0.47 at lag 4 on every noisy null day, against a band of ±0.09.
    null_seed : int
        Seed of the first null run (run k uses ``null_seed + k``).

    Examples
    --------
    >>> s = PCCSettings(max_lag=30, null_runs=0)
    >>> s.max_lag, s.fir_lags, s.threshold, s.confidence
    (30, 10, 0.01, 0.95)
    >>> PCCSettings(prefilter="ewma")
    Traceback (most recent call last):
        ...
    mpmkit.errors.DataError: prefilter='ewma' must be 'difference' or 'none'
    """

    max_lag: int = 50
    fir_lags: int = 10
    mv_signal: MVSignal = "measured"
    setpoint_lags: int = 120
    prefilter: Prefilter = "difference"
    threshold: float = 0.01
    confidence: float = 0.95
    min_share_left: float = 1e-3
    peak_min_lag: int = 3
    null_runs: int = 4
    null_seed: int = 0

    def __post_init__(self) -> None:
        if self.max_lag < 0 or self.fir_lags < 0 or self.setpoint_lags < 0:
            raise DataError("lags must be >= 0")
        if isinstance(self.null_runs, bool) or not 0 <= self.null_runs <= 100:
            raise SettingsError(
                f"null_runs={self.null_runs!r}: a whole number from 0 to 100",
                parameter="null_runs",
            )
        if self.mv_signal not in ("measured", "setpoint"):
            raise DataError(f"mv_signal={self.mv_signal!r} must be 'measured' or 'setpoint'")
        if self.prefilter not in ("difference", "none"):
            raise DataError(f"prefilter={self.prefilter!r} must be 'difference' or 'none'")
        if not 0 < self.confidence <= MAX_CONFIDENCE:
            raise SettingsError(
                f"confidence={self.confidence!r} must be in (0, {MAX_CONFIDENCE}]",
                parameter="confidence",
            )


@dataclass(frozen=True)
class PCCResult:
    """Partial cross-correlations of every channel, their means and verdicts.

    Arrays are (n_out, n_in, …): ``corr[j, i, k]`` correlates ε_ui(t) with ε_ej(t + k).

    Examples
    --------
    >>> import mpmkit
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0)
    >>> res = partial_correlation(record)
    >>> res.corr.shape, int(res.lags[-1]), res.n_samples
    ((2, 2, 51), 50, 480)
    >>> res.verdict.tolist()  # rows: CVs XD, XB; columns: MVs R, S
    [['inconclusive', 'inconclusive'], ['yes', 'yes']]
    """

    model: ProcessModel
    lags: np.ndarray
    corr: np.ndarray
    mean: np.ndarray
    band: np.ndarray
    verdict: np.ndarray
    verdict_paper: np.ndarray
    settings: PCCSettings
    n_samples: int
    mv_signal: str
    method: str = "pcc"
    warnings: tuple[str, ...] = ()
    #: per channel: the largest |correlation|'s value and lag, and its (Bonferroni) band
    peak: np.ndarray | None = None
    peak_lag: np.ndarray | None = None
    peak_band: np.ndarray | None = None
    #: per MV: share of its variance left after partialling the other MVs
    share_left: np.ndarray | None = None
    #: the closed-loop null's mean correlation per lag (None: tested against 0)
    null: np.ndarray | None = None
    #: channels significant against 0 that no null could check (set-points or tuning
    #: missing): ``inconclusive``
    unchecked: np.ndarray | None = None

    def channels(self) -> list[dict]:
        out = []
        for j, yv in enumerate(self.model.outputs):
            for i, uv in enumerate(self.model.inputs):
                if self.model.G[j, i] is None:
                    continue
                out.append(
                    {
                        "output": yv.name,
                        "input": uv.name,
                        "mismatch": str(self.verdict[j, i]),
                        "average_partial_correlation": float(self.mean[j, i]),
                        "significance_band": float(self.band[j, i]),
                        "closed_loop_null_mean": self._null_mean(j, i),
                        "mismatch_paper_rule": str(self.verdict_paper[j, i]),
                        "rules_agree": bool(self.verdict[j, i] == self.verdict_paper[j, i]),
                        **self._peak(j, i),
                    }
                )
        return out

    def _null_mean(self, j: int, i: int) -> float | None:
        """The closed-loop null's mean over lags (None: tested against 0)."""
        return None if self.null is None else float(self.null[j, i].mean())

    def _peak(self, j: int, i: int) -> dict:
        if self.peak is None:
            return {}
        out = {
            "peak_partial_correlation": float(self.peak[j, i]),
            "peak_lag_samples": int(self.peak_lag[j, i]),
            "peak_significance_band": float(self.peak_band[j, i]),
            "mv_share_left": float(self.share_left[i]),
        }
        if self.null is not None:
            out["peak_closed_loop_null"] = float(self.null[j, i, self.peak_lag[j, i]])
        if self.verdict[j, i] == "inconclusive":
            out["reason"] = self._reason(j, i)
        return out

    def _reason(self, j: int, i: int) -> str:
        """Why channel (j, i) is inconclusive, and what would decide it."""
        name = self.model.inputs[i].name
        if self.unchecked is not None and self.unchecked[j, i]:
            return (
                "significant against 0, but without the record's set-points and MPC tuning "
                "no closed-loop null tells it from noise fed back through the MPC"
            )
        if self.share_left[i] < self.settings.min_share_left:
            return (
                f"only {self.share_left[i]:.1e} of {name}'s variance is left after "
                "partialling the other MVs: they moved together"
            )
        null = self._null_mean(j, i) or 0.0
        mean = abs(float(self.mean[j, i]) - null)
        band, thr = float(self.band[j, i]), self.settings.threshold
        about = f"the mean {self.mean[j, i]:+.3g}" + (
            f" less the closed-loop null's {null:+.3g}" if self.null is not None else ""
        )
        text = (
            f"no significant correlation, but its band ±{band:.3g} about {about} reaches "
            f"past the paper's ±{thr:g}, so a match is not shown"
        )
        if mean < thr:  # the band shrinks as 1/√N
            text += f"; about {(band / (thr - mean)) ** 2:.2g}× this record would show it"
        return text

    def to_dict(self) -> dict:
        return {
            "method": self.method,
            "mv_signal": self.mv_signal,
            "n_samples": self.n_samples,
            "max_lag": self.settings.max_lag,
            "fir_lags": self.settings.fir_lags,
            "threshold_paper": self.settings.threshold,
            "confidence": self.settings.confidence,
            "warnings": list(self.warnings),
            "channels": self.channels(),
        }

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame(self.channels())

    def table3(self):
        """The paper's Table 3 layout: rows ε_e (CVs), columns ε_u (MVs), signed means."""
        import pandas as pd

        return pd.DataFrame(
            self.mean,
            index=[f"e_{v.name}" for v in self.model.outputs],
            columns=[f"u_{v.name}" for v in self.model.inputs],
        )

    def summary(self) -> Summary:
        """The per-channel table, with what the words mean and the warnings (`pcc_summary`).

        Returns
        -------
        Summary
        """
        from mpmkit.detection._summary import pcc_summary

        return pcc_summary(self)

    def plot(self):
        """3 × 3 grid of partial cross-correlation against lag (paper Fig. 3)."""
        from mpmkit.detection._plots import plot_pcc

        return plot_pcc(self)


def _longest_segment(record: Record) -> tuple[Record, list[str]]:
    """The record itself, or its longest gap-free segment (the lagged regressions need one
    gap-free run), with a warning at the caller of `partial_correlation` and in the result."""
    segs = record.segment_slices()
    if len(segs) <= 1:
        return record, []
    seg = max(segs, key=lambda s: s.stop - s.start)
    note = (
        f"record has {len(segs)} segments; partial correlation uses the longest "
        f"({seg.stop - seg.start} samples)"
    )
    warnings.warn(note, UserWarning, stacklevel=3)
    r = None if record.r is None else record.r[seg]
    part = replace(record, time=record.time[seg], u=record.u[seg], y=record.y[seg], r=r,
                   segments=(0,))  # fmt: skip
    return part, [note]


def _check_length(n: int, settings: PCCSettings) -> None:
    need = 4 * (settings.max_lag + 2 * settings.fir_lags + 1)
    if n < need:
        raise DataError(
            f"too little data for partial correlation: {n} samples; need at least {need}"
        )


def _mv_signal(record: Record, du: np.ndarray, settings: PCCSettings) -> np.ndarray:
    """The MV signal correlated with the residuals: the recorded MVs or their
    set-point-driven part û^r (the projection of u on lags of the moving set-points)."""
    if settings.mv_signal != "setpoint":
        return du
    model = record.model
    n_out, n_in = model.G.shape
    if record.r is None:
        raise DataError("mv_signal='setpoint' needs recorded set-points")
    dr = record.dr
    moving = [k for k in range(n_out) if model.outputs[k].moves(dr[:, k])]
    if len(moving) < n_in:
        raise DataError(
            f"mv_signal='setpoint' needs at least {n_in} moving set-points; "
            f"the record has {len(moving)}"
        )
    R = lagged(dr[:, moving], range(settings.setpoint_lags + 1))
    return du - residual(du, R)


def _correlations(
    model: ProcessModel, u_sig: np.ndarray, e: np.ndarray, settings: PCCSettings
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Partial cross-correlation of ε_u and ε_e at lags 0 … max_lag (n_out, n_in, lags),
    the half-width of its significance band for the mean (n_out, n_in), and per MV the
    share of its variance left after partialling the others (n_in,)."""
    n_out, n_in = model.G.shape
    left = np.ones(n_in)
    lags = range(-settings.fir_lags, settings.fir_lags + 1)
    z = float(ndtri(0.5 + settings.confidence / 2))
    corr = np.zeros((n_out, n_in, settings.max_lag + 1))
    band = np.zeros((n_out, n_in))
    e_scale = np.array([v.range for v in model.outputs])
    for i in range(n_in):
        others = [k for k in range(n_in) if k != i]
        Z = lagged(u_sig[:, others], lags)
        eps_u = residual(u_sig[:, [i]], Z)[:, 0]  # eq. 6
        var_u = float(np.var(u_sig[:, i]))
        left[i] = float(np.var(eps_u)) / var_u if var_u > 0 else 0.0
        eps_e = residual(e, Z)  # eq. 7, every CV at once
        for j in range(n_out):
            ej = eps_e[:, j]
            if np.std(e[:, j]) <= 1e-12 * e_scale[j]:
                ej = np.zeros_like(ej)  # the model is exact on this CV: no correlation
            corr[j, i] = xcorr(eps_u, ej, settings.max_lag)
            band[j, i] = z * bartlett_sd(eps_u, ej) if np.any(ej) else 0.0
    return corr, band, left


def _arrays(record: Record, settings: PCCSettings):
    """(corr, band, share left, residual e before the prefilter) of one record."""
    model = record.model
    du = record.du
    yhat = model.G.channel_outputs(du, model.sample_time).sum(axis=1).T  # (n, n_out)
    e = record.dy - yhat  # eq. 3
    u_sig = _mv_signal(record, du, settings)
    ef = e
    if settings.prefilter == "difference":
        u_sig = np.diff(u_sig, axis=0)
        ef = np.diff(e, axis=0)
    corr, band, left = _correlations(model, u_sig, ef, settings)
    return corr, band, left, e


def _noise_sigma(e: np.ndarray) -> np.ndarray:
    """Per column, the σ of white noise in ``e`` from its second differences (a robust
    scale, MAD / 0.6745, over √6): a smooth response adds almost nothing, and the few large
    values at a step's transient are ignored."""
    d2 = np.diff(e, n=2, axis=0)
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return mad / 0.6745 / math.sqrt(6.0)


def _closed_loop_null(record: Record, e: np.ndarray, settings: PCCSettings, null: NullRuns | None):
    """The mean correlations a matched plant shows in this closed loop (n_out, n_in, lags),
    a note, and what is missing to simulate it ("": nothing). (None, "", "") when not
    asked for or the record says it is noise-free (the simulator's); (None, "", WHAT) when
    the record lacks its set-points or its MPC's tuning, or no ``null`` was given: a null
    simulated without them has other correlations than the loop that ran (a dithered mill
    day taken at constant set-points gave JT and SLEV `yes` on a matched plant).

    ``null_runs`` runs from ``null`` (the model as its own plant under the record's MPC
    tuning, with its set-points and white measurement noise of the σ its residuals show,
    `_noise_sigma`) go through the same analysis; their mean is what the feedback of noise
    puts into the partial correlations. The observed correlations are tested against it,
    with the band widened by √(1 + 1/runs) for its own error."""
    if settings.null_runs == 0 or record.noise_free:
        return None, "", ""  # not asked for, or simulated without noise: nothing fed back
    model = record.model
    r = record.r
    missing = [what for what, lacking in (
        ("the record's set-points", r is None or not np.all(np.isfinite(r))),
        ("its MPC's tuning (a model file's [mpc])",
         record.tuning is None or record.tuning_source == "defaults"),
        (_NO_NULL, null is None),
    ) if lacking]  # fmt: skip
    if missing:
        return None, "", " and ".join(missing)
    sigma = _noise_sigma(e)
    noise = {v.name: float(x) for v, x in zip(model.outputs, sigma, strict=True)
             if x > 1e-9 * v.range}  # fmt: skip
    if not noise:
        return None, "", ""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sims = null(record, noise, settings.null_runs, settings.null_seed)
        runs = [_arrays(sim, settings)[0] for sim in sims]
    sig = ", ".join(f"{k}={v:.3g}" for k, v in noise.items())
    note = (
        f"tested against a closed-loop null: {settings.null_runs} runs of the model as its "
        f"own plant under the record's MPC tuning, with its set-points and noise σ {sig} "
        "from the residuals (in closed loop the noise feeds back into the MVs, and "
        "partialling turns it into correlations a matched plant shows too); the null is "
        "as good as that tuning"
    )
    return np.mean(runs, axis=0), note, ""


def _unchecked(verdict: np.ndarray, missing: str, notes: list[str]) -> np.ndarray:
    """The channels significant against 0 that no null could check (``missing`` names what
    the null lacked), turned ``inconclusive`` in ``verdict``, with a note."""
    unchecked = np.zeros(verdict.shape, dtype=bool)
    if not missing:
        return unchecked
    unchecked = verdict == "yes"
    verdict[unchecked] = "inconclusive"
    notes.append(
        f"without {missing} no closed-loop null can be simulated, and in closed loop "
        "noise fed back through the MPC correlates like a mismatch (Wood–Berry XB/R: "
        "−0.47 at lag 4 on every matched day): "
        + (
            f"{int(unchecked.sum())} significant correlation(s) are inconclusive; give "
            f"{missing} to test them"
            if unchecked.any()
            else "no correlation was significant"
        )
    )
    return unchecked


def _collinear(model, left, band, settings, verdict, verdict_paper, notes) -> None:
    """An MV of which partialling left too little: its channels ``inconclusive``, a note."""
    n_out, n_in = model.G.shape
    for i in np.flatnonzero(left < settings.min_share_left):
        others = ", ".join(v.name for k, v in enumerate(model.inputs) if k != i)
        note = (
            f"after partialling {others}, only {left[i]:.1e} of {model.inputs[i].name}'s "
            f"variance is left (need {settings.min_share_left:g}): the MVs moved together, so "
            f"partial correlation cannot tell {model.inputs[i].name}'s channels from theirs"
            + (
                "; move the MVs independently (set-point dither on every CV) to separate them"
                if n_in <= n_out
                else f": with {n_in} MVs and {n_out} set-points the MPC cannot move them "
                "independently, so only an MV test (or the PMR estimate) separates them"
            )
        )
        notes.append(note)
        rows = band[:, i] > 0  # a row whose residual is flat stays 'no': nothing to explain
        verdict[rows, i] = "inconclusive"
        verdict_paper[rows, i] = "inconclusive"


def _tested(corr: np.ndarray, band: np.ndarray, null: np.ndarray | None,
            settings: PCCSettings) -> dict:  # fmt: skip
    """Means, largest lags, their bands and both verdicts of the correlations ``corr``,
    against the closed-loop ``null`` when one was run (and against 0 otherwise)."""
    # against the closed-loop null: its mean taken out, the band widened for its error
    d = corr if null is None else corr - null
    if null is not None:
        band = band * math.sqrt(1 + 1 / settings.null_runs)
    mean = corr.mean(axis=-1)
    mean_d = d.mean(axis=-1)
    lo = min(settings.peak_min_lag, settings.max_lag)
    peak_lag = lo + np.abs(d[..., lo:]).argmax(axis=-1)
    peak = np.take_along_axis(corr, peak_lag[..., None], axis=-1)[..., 0]
    peak_d = np.take_along_axis(d, peak_lag[..., None], axis=-1)[..., 0]
    # the largest of the searched lags: a Bonferroni band, so chance alone stays rare
    z = float(ndtri(0.5 + settings.confidence / 2))
    n_lags = settings.max_lag + 1 - lo
    zb = float(ndtri(1 - (1 - settings.confidence) / (2 * n_lags)))
    peak_band = band * zb / z
    significant = (np.abs(mean_d) > np.maximum(band, 1e-12)) | (
        np.abs(peak_d) > np.maximum(peak_band, 1e-12)
    )
    # 'no' only when the mean's whole band lies within the paper's threshold, as PMR's
    # 'none' needs its interval within the tolerance: a correlation too noisy to exclude
    # 0.01 is no evidence of a match
    clear = np.abs(mean_d) + band <= settings.threshold
    verdict = np.where(significant, "yes", np.where(clear, "no", "inconclusive")).astype(object)
    verdict_paper = np.where(np.abs(mean) > settings.threshold, "yes", "no").astype(object)
    return {
        "mean": mean,
        "band": band,
        "peak": peak,
        "peak_lag": peak_lag,
        "peak_band": peak_band,
        "verdict": verdict,
        "verdict_paper": verdict_paper,
    }


def partial_correlation(
    record: Record, settings: PCCSettings | None = None, *, null: NullRuns | None = None
) -> PCCResult:
    """Partial correlation analysis of every channel (paper eq. 3, 5–7).

    Parameters
    ----------
    record : Record
        Recorded MVs and CVs (and set-points for ``mv_signal="setpoint"``) with the model.
    settings : PCCSettings, optional
    null : callable, optional
        ``null(record, sigma, runs, seed)`` → the runs of the closed-loop null the
        significance test is taken against (`mpmkit.simulation.closed_loop_null`; used
        when ``settings.null_runs`` > 0 and the record is noisy). Without it, a
        correlation significant against 0 on noisy data is ``inconclusive``, with a note.

    Returns
    -------
    PCCResult
        Correlations, their means and bands, both verdicts per channel.

    Examples
    --------
    >>> import mpmkit
    >>> rec = mpmkit.simulate(mpmkit.models.wood_berry(), "none", "step", hours=5)
    >>> res = partial_correlation(rec, null=mpmkit.simulation.closed_loop_null)
    >>> res.corr.shape, res.verdict.tolist()
    ((2, 2, 51), [['no', 'no'], ['no', 'no']])
    """
    settings = settings or PCCSettings()
    record, notes = _longest_segment(record)
    model = record.model
    n = record.n_samples
    _check_length(n, settings)
    corr, band, left, e_raw = _arrays(record, settings)
    null_mean, note, missing = _closed_loop_null(record, e_raw, settings, null)
    notes += [note] if note else []
    t = _tested(corr, band, null_mean, settings)
    verdict, verdict_paper, band = t["verdict"], t["verdict_paper"], t["band"]
    unchecked = _unchecked(verdict, missing, notes)
    _collinear(model, left, band, settings, verdict, verdict_paper, notes)
    return PCCResult(
        model=model,
        lags=np.arange(settings.max_lag + 1),
        corr=corr,
        mean=t["mean"],
        band=band,
        verdict=verdict.astype(str),
        verdict_paper=verdict_paper.astype(str),
        settings=settings,
        n_samples=n,
        mv_signal=settings.mv_signal,
        warnings=tuple(notes),
        peak=t["peak"],
        peak_lag=t["peak_lag"],
        peak_band=t["peak_band"],
        share_left=left,
        null=null_mean,
        unchecked=unchecked,
    )
