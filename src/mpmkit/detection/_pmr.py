"""Plant-model ratio for MIMO systems with partial cross-spectral decoupling (paper §5).

For CV row i the model is run on the **recorded** MVs, giving the per-channel outputs
ŷ_ij = Ĝ_ij u_j (paper eq. 10), and y_i = Σ_j Π_ij ŷ_ij + d_i. The decoupled ratio of
eq. 17, with Z = {ŷ_ik, k ≠ j}, equals the j-th entry of the multi-input estimate

    Π_i(ω) = S_XX(ω)⁻¹ s_Xy(ω),   X = [ŷ_i1 … ŷ_in]

(Schur complement; SPEC §5), computed here for all j at once. With set-points recorded, the
instrumented form Π_i = (S_RX)⁻¹ s_Ry stays unbiased when measurement noise on y feeds back
into u through the controller.

The default estimate is in the time domain (`mpmkit.detection.timedomain`): a
prediction-error fit of each row on the recorded MVs, which uses all the MV motion, also
the part that noise drives through the controller; Π̂(ω) is then G(p̂)/Ĝ. Both estimators
run through the same stages: prepare the record (sampling, warm-up, segments, MVs that never
move), estimate each row, judge each channel by one set of Table 2 rules
(`mpmkit.detection._verdicts`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

import mpmkit.detection.timedomain as td
from mpmkit.data import Record
from mpmkit.detection._estimators import DEFAULT_ESTIMATOR, ESTIMATORS, Estimator
from mpmkit.detection._fit import estimate_channel
from mpmkit.detection._gates import RECORD_GATES, Evidence, apply_gates
from mpmkit.detection._ratio import ratio_response
from mpmkit.detection._spectral import (
    cross_spectral_matrix,
    multiple_coherence,
    partial_coherence,
    regression_frf,
)
from mpmkit.detection._verdicts import ChannelFit, Tolerances, inconclusive_fit, judge, pole_limit
from mpmkit.errors import DataError, SettingsError
from mpmkit.limits import FAR_FROM_OP
from mpmkit.models import ProcessModel

__all__ = ["ESTIMATE_KEYS", "ESTIMATORS", "PMRResult", "PMRSettings", "estimate_pmr"]


class MismatchWarning(UserWarning):
    """Data that limit the diagnosis (an MV that never moves, a short record, …)."""


@dataclass(frozen=True)
class PMRSettings:
    """Settings of the PMR estimator and its verdicts.

    Parameters
    ----------
    nperseg : int, optional
        Welch segment length in samples (spectral estimators). Default: the largest power
        of two giving at least 8 segments with 50 % overlap, between 256 and 16384.
    estimator : {"time", "spectral", "direct", "setpoint", "auto"}
        ``time`` (default): prediction-error fit of each row in the time domain.
        ``direct``: Π_i = S_XX⁻¹ s_Xy (eq. 17). ``setpoint``: instrumented by the recorded
        set-points. ``spectral`` (or ``auto``): ``setpoint`` when the record has at least
        as many moving set-points as the row has channels, else ``direct``.
    noise_model : bool
        Time-domain estimator: fit an autoregressive noise model chosen by BIC (True), or
        take the noise as white.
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
    estimator: Estimator = DEFAULT_ESTIMATOR
    noise_model: bool = True
    coherence_min: float = 0.5
    max_frequency: float = 0.9
    warmup: float | None = None
    stationarity_factor: float = 1.8
    tolerances: Tolerances = field(default_factory=Tolerances)

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise SettingsError(f"estimator={self.estimator!r} is not one of {ESTIMATORS}")
        if self.nperseg is not None and self.nperseg < 16:
            raise SettingsError(f"nperseg={self.nperseg} is too short (at least 16)")
        if not 0 <= self.coherence_min < 1:
            raise SettingsError(f"coherence_min={self.coherence_min} must be in [0, 1)")
        if not 0 < self.max_frequency <= 1:
            raise SettingsError(f"max_frequency={self.max_frequency} must be in (0, 1]")
        if self.warmup is not None and not (math.isfinite(self.warmup) and self.warmup >= 0):
            raise SettingsError(f"warmup={self.warmup!r} must be a finite time >= 0")

    @property
    def spectral(self) -> bool:
        """True for the Welch-based estimators (all but ``time``)."""
        return self.estimator != "time"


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
    rows : per CV row, the time-domain fit's noise model and whiteness test (empty for a
        spectral estimate).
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
    rows: tuple[dict, ...] = ()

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
                        "delay": _delay_dict(fit, self.model),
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
            "pole_limit": pole_limit(self.model.sample_time, t),
            "units": _units(self.model.time_unit),
            "warnings": list(self.warnings),
            "rows": list(self.rows),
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
                key = next(k for k in ESTIMATE_KEYS if k in d)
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


#: The key of the estimate in each parameter's dict of `PMRResult.channels`.
ESTIMATE_KEYS = ("ratio", "time_constant_ratio", "plant_pole", "difference")


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _delay_dict(fit: ChannelFit, model: ProcessModel) -> dict:
    """Δθ in the model's time unit (named) and in samples."""
    d = fit.delay.to_dict("difference")
    ts = model.sample_time
    d["unit"] = model.time_unit
    d["difference_samples"] = None if d["difference"] is None else d["difference"] / ts
    d["ci_samples"] = [None if v is None else v / ts for v in d["ci"]]
    return d


@dataclass(frozen=True)
class _Prepared:
    """A record made ready for estimation: deviation signals per gap-free segment."""

    record: Record
    segments: list[slice]
    skip: int
    still: list[int]
    notes: list[str]
    #: rows whose CV never changes (a dead sensor): nothing to fit
    dead: tuple[int, ...] = ()

    @property
    def model(self) -> ProcessModel:
        return self.record.model

    @property
    def n_cost(self) -> int:
        return sum(max(s.stop - s.start - self.skip, 0) for s in self.segments)

    @property
    def longest(self) -> int:
        return max((s.stop - s.start - self.skip for s in self.segments), default=0)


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


def _prepare(record: Record, settings: PMRSettings) -> _Prepared:
    """Stage 1: sampling checks, warm-up, segments and MVs that never move."""
    model = record.model
    _check_sampling(record)
    ts = model.sample_time
    notes: list[str] = []
    warmup = settings.warmup
    if warmup is None:
        # only a record's first segment starts at rest: one after a gap starts wherever
        # the loop was
        if record.starts_at_rest and len(record.segment_slices()) == 1:
            warmup = 0.0
        else:
            taus = [e.time_constant for _, _, e in model.G if e is not None and e.alpha > 0]
            finite = [t for t in taus if t * 10 < record.n_samples * ts]
            warmup = min(3 * max(finite, default=0.0), 0.1 * record.n_samples * ts)
            if warmup > 0:
                notes.append(
                    f"{_not_at_rest(record)}: the first {warmup:.4g} "
                    f"{model.time_unit} ({round(warmup / ts)} samples) of each of its "
                    f"{len(record.segment_slices())} segment(s) are a warm-up, left out"
                )
    skip = round(warmup / ts)
    segments = [s for s in record.segment_slices() if (s.stop - (s.start or 0)) > skip]
    segments = [slice(s.start or 0, s.stop) for s in segments]
    if not segments:
        raise DataError(f"no segment is longer than the warm-up of {skip} samples")
    u = np.concatenate([record.u[s][skip:] for s in segments])
    still = [j for j, v in enumerate(model.inputs) if np.std(u[:, j]) <= 1e-9 * v.range]
    for j in still:
        notes.append(f"MV {model.inputs[j].name} never moves: its channels are inconclusive")
    y = np.concatenate([record.y[s][skip:] for s in segments])
    dead = tuple(i for i, v in enumerate(model.outputs) if np.std(y[:, i]) <= 1e-12 * v.range)
    for i in dead:
        notes.append(
            f"CV {model.outputs[i].name} never changes over the record (a dead sensor, or a "
            "constant in the export): its row is inconclusive"
        )
    return _Prepared(record, segments, skip, still, notes, dead)


def _not_at_rest(record: Record) -> str:
    if record.starts_at_rest:
        return "the record's segments after its first do not start at rest"
    return "the record does not say it starts at rest"


def _row_columns(prep: _Prepared, i: int) -> list[int]:
    G = prep.model.G
    if i in prep.dead:
        return []
    return [j for j in range(G.shape[1]) if G[i, j] is not None and j not in prep.still]


def _without_still(prep: _Prepared, i: int, du: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Row ``i``'s CV less the model's response to the MVs that never move: they teach
    nothing about their channels, whose part is taken at the model (an integrating
    channel's MV held off its operating point is a ramp, which no constant absorbs)."""
    model = prep.model
    out = dy
    for j in prep.still:
        e = model.G[i, j]
        if e is not None:
            out = out - td.response(e, 1.0, None, 0.0, model.sample_time, du[:, j])
    return out


def _still_fits(prep: _Prepared, i: int, fits: list[ChannelFit | None]) -> None:
    for j in prep.still:
        if prep.model.G[i, j] is not None:
            fits[j] = inconclusive_fit(False, "MV never moves")
    if i in prep.dead:
        for j in range(prep.model.G.shape[1]):
            if prep.model.G[i, j] is not None and fits[j] is None:
                fits[j] = inconclusive_fit(False, "CV never changes")


def _units(unit: str) -> dict[str, str]:
    """The unit of every dimensional field of `PMRResult.to_dict` (the ratios are [-])."""
    return {
        "sample_time": unit,
        "pole_limit": f"1/{unit}",
        "plant_pole": f"1/{unit}",
        "difference": unit,
        "difference_samples": "samples",
        "record_needed": unit,
        "ratio": "-",
        "time_constant_ratio": "-",
    }


def _with_horizon(settings: PMRSettings, record: Record) -> PMRSettings:
    """The pole tolerance over the MPC's own prediction horizon when the record names it
    (the simulator records its tuning) and the settings keep the default."""
    horizon = (record.meta.get("tuning") or {}).get("horizon")
    tol = settings.tolerances
    default = Tolerances().horizon_samples
    if isinstance(horizon, int) and horizon >= 1 and tol.horizon_samples == default:
        return replace(settings, tolerances=replace(tol, horizon_samples=horizon))
    return settings


def estimate_pmr(record: Record, settings: PMRSettings | None = None) -> PMRResult:
    """Estimate Π̂_ij(ω) for every channel from closed-loop data and diagnose each channel.

    Parameters
    ----------
    record : Record
        Recorded MVs, CVs (and set-points) with the controller's model.
    settings : PMRSettings, optional
        Estimator settings and verdict tolerances; the default estimator is the
        time-domain fit (``estimator="time"``).

    Returns
    -------
    PMRResult
        Ratios with standard errors, the band each row is judged on, and for each channel
        the fitted (K_p/K_m, τ_p/τ_m, θ_p − θ_m) with Table 2 verdicts.
    """
    settings = _with_horizon(settings or PMRSettings(), record)
    prep = _prepare(record, settings)
    if settings.spectral:
        result = _estimate_spectral(prep, settings)
    else:
        result = _estimate_time(prep, settings)
    result = _hold_unit_gains(result, prep.record)
    for note in result.warnings:
        warnings.warn(note, MismatchWarning, stacklevel=2)
    return result


# -- a column in another unit --------------------------------------------------------------
#: A variable whose data sit this many times (or this share) of its model operating point,
#: and `FAR_FROM_OP` of its range from it, may be in another unit (kg/s for t/h: 3.6;
#: mmH₂O for Pa: 9.8; lb/h for kg/h: 2.2) or far from where the model holds.
UNIT_FACTOR = 1.8
#: A gain ratio within this factor of the levels' (or its interval holding it) matches it.
UNIT_MATCH = 1.15


def _level_factors(record: Record) -> dict[str, tuple[float, bool]]:
    """Per variable whose operating point is away from 0 (≥ 5 % of its range) and whose
    data sit `UNIT_FACTOR` or more from it (same sign) and `FAR_FROM_OP` of its range away:
    (median over operating point, whether the median lies outside the limits)."""
    model = record.model
    out = {}
    for v, x in (*zip(model.inputs, record.u.T, strict=True),
                 *zip(model.outputs, record.y.T, strict=True)):  # fmt: skip
        if not abs(v.op) >= 0.05 * v.range or x.size == 0:
            continue
        med = float(np.median(x))
        r = med / v.op
        far = abs(med - v.op) >= FAR_FROM_OP * v.range
        if r > 0 and abs(math.log(r)) >= math.log(UNIT_FACTOR) and far:
            out[v.name] = (r, not v.low <= med <= v.high)
    return out


def _unit_notes(model: ProcessModel, factors: dict, matched: dict, unit: set) -> list[str]:
    """Per variable at a factor of its operating point: where its data sit, and whether
    its gain directions were withheld (``unit``) or kept."""
    variables = {v.name: v for v in (*model.inputs, *model.outputs)}
    notes = []
    for name, (r, outside) in factors.items():
        v, chans = variables[name], matched[name]
        where = (
            f"{name}'s data sit at {r:.3g}× its operating point {v.op:g} {v.unit} (median "
            f"{r * v.op:.4g}{', outside its limits' if outside else ''})"
        )
        if name not in unit:
            notes.append(
                f"{where}: no channel's gain ratio matches that factor, so the verdicts are "
                "kept; is the model linearised where the plant runs?"
            )
            continue
        why = (
            f", and the gain ratio{'s' if len(chans) > 1 else ''} of {', '.join(chans)} "
            f"match{'' if len(chans) > 1 else 'es'} that factor"
            if chans
            else ""
        )
        notes.append(
            f"{where}{why}: {name} is most likely recorded in another unit than {v.unit} "
            "(kg/s against t/h is 1/3.6, mmH₂O against Pa 1/9.8); convert the column, or "
            f"correct the model's operating point, and diagnose again. The gain directions "
            f"of {name}'s channels are withheld"
        )
    return notes


def _hold_unit_gains(result: PMRResult, record: Record) -> PMRResult:
    """Withhold the gain directions of a variable that looks recorded in another unit.

    A flow logged in kg/s against a model in t/h sits at 1/3.6 of its operating point,
    and its channels then fit gain ratios of 3.6 times the plant's: a furnace's matched
    TOUT/FEED read `higher` 3.78, and one changed ×0.8 read `higher` 2.86. A draft in mmH₂O
    against Pa sits at 1/9.8 and its row fits 0.10. A variable whose data sit at a factor
    of its operating point (`_level_factors`) looks recorded in another unit when its
    median lies outside its limits, or when a channel's gain ratio, clear of 1, matches
    the factor r_y / r_u its CV's and MV's levels imply; the gain directions of all its
    channels are then withheld, with a note naming it (dynamics and delays stand: a unit
    scales only the gain). Data legitimately run far from the operating point, within the
    limits and with no such match, keep their verdicts (a note says where they sit)."""
    factors = _level_factors(record)
    if not factors:
        return result
    model = result.model
    fits = [list(r) for r in result.fits]

    ratio = {n: r for n, (r, _) in factors.items()}

    def expected(i: int, j: int) -> float:
        return ratio.get(model.outputs[i].name, 1.0) / ratio.get(model.inputs[j].name, 1.0)

    matched: dict[str, list[str]] = {n: [] for n in factors}
    for i, j, _ in model.G:
        f = fits[i][j]
        names = [n for n in (model.outputs[i].name, model.inputs[j].name) if n in factors]
        if f is None or not names or not math.isfinite(f.gain.estimate):
            continue
        want, (lo, hi), g = expected(i, j), f.gain.ci, f.gain.estimate
        clear = not lo <= 1.0 <= hi
        if (clear and lo <= want <= hi) or (
            g > 0 and abs(math.log(g / want)) < math.log(UNIT_MATCH)
        ):
            for n in names:
                matched[n].append(f"{model.outputs[i].name}/{model.inputs[j].name}")
    unit = {n for n, (_, outside) in factors.items() if outside or matched[n]}
    for i, j, _ in model.G:
        f = fits[i][j]
        names = [n for n in (model.outputs[i].name, model.inputs[j].name) if n in unit]
        if f is None or not names:
            continue
        why = (
            f"{' and '.join(names)} look{'s' if len(names) == 1 else ''} recorded in another "
            f"unit (ratio {f.gain.estimate:.3g}; the levels' factor {expected(i, j):.3g})"
        )
        ev = Evidence(model.G[i, j], result.settings.tolerances, model.sample_time, unit=why)
        fits[i][j] = apply_gates(f, ev, RECORD_GATES)
    notes = list(result.warnings) + _unit_notes(model, factors, matched, unit)
    return replace(result, fits=tuple(tuple(r) for r in fits), warnings=tuple(notes))


# -- the time-domain estimate ------------------------------------------------------------
#: Shortest gap-free segment (samples) the time-domain fit accepts.
MIN_SAMPLES_TIME = 100


def _estimate_time(prep: _Prepared, settings: PMRSettings) -> PMRResult:
    """Stage 2 (time domain): fit each row, judge each channel, report Π(ω) from the fit."""
    model, rec = prep.model, prep.record
    ts, tol = model.sample_time, settings.tolerances
    n_out, n_in = model.G.shape
    notes = list(prep.notes)
    if prep.longest < MIN_SAMPLES_TIME:
        raise DataError(
            f"too little data for PMR: the longest segment has {prep.longest} samples after "
            f"a warm-up of {prep.skip}; the time-domain fit needs at least {MIN_SAMPLES_TIME}"
        )
    length = prep.n_cost * ts
    w_low = 2 * math.pi / (prep.longest * ts)
    du = rec.du  # the CVs' deviations one row at a time (a year of 10-s data: 25 MB each)
    excited = _setpoints_move(prep)
    fits: list[list[ChannelFit | None]] = []
    rows: list[dict] = []
    for i in range(n_out):
        cols = _row_columns(prep, i)
        row_fits: list[ChannelFit | None] = [None] * n_in
        _still_fits(prep, i, row_fits)
        if cols:
            els = [model.G[i, j] for j in cols]
            integ = [e.alpha < tol.pole * w_low for e in els]
            data = td.RowData(
                u=[du[s] for s in prep.segments],
                y=[
                    _without_still(prep, i, du[s], rec.y[s, i] - model.y_op[i])
                    for s in prep.segments
                ],
                skip=prep.skip,
                away=tuple(not (rec.starts_at_rest and s.start == 0) for s in prep.segments),
                empty=tuple(
                    j for j in range(n_in) if model.G[i, j] is None and j not in prep.still
                ),
            )
            rf, edge = td.fit_row_with_edges(
                els, cols, data, ts, integ, noise_model=settings.noise_model, tol=tol
            )
            estimates = rf.estimates(integ, length)
            judged = [judge(e, est, tol, ts) for e, est in zip(els, estimates, strict=True)]
            rows.append(_row_dict(model, i, rf))
            misfit = _misfit(model, i, rf, notes)
            noise = _noise_dependence(rf, excited)
            if noise:
                notes.append(f"row {model.outputs[i].name}: {noise}; verdicts withheld")
            for c, j in enumerate(cols):
                ev = Evidence(
                    els[c], tol, ts, edge=_channel_edge(edge, c), misfit=misfit, noise=noise
                )
                row_fits[j] = apply_gates(judged[c], ev)
            del rf, edge  # the edge check holds the row's model and its caches
        fits.append(row_fits)
    omega = _omega_grid(prep.longest, ts)
    Pi, se = _fitted_curves(model, fits, omega, ts)
    nf = omega.size
    return PMRResult(
        model=model,
        omega=omega,
        Pi=Pi,
        stderr=se,
        coherent=np.ones((n_out, nf), dtype=bool),
        multiple_coherence=np.full((n_out, nf), np.nan),
        partial_coherence=np.full((n_out, n_in, nf), np.nan),
        fits=tuple(tuple(r) for r in fits),
        settings=settings,
        estimator="time",
        n_averages=0,
        nperseg=0,
        n_samples=prep.n_cost,
        warnings=tuple(notes),
        rows=tuple(rows),
    )


#: Below this p-value of the residual tests (whiteness, correlation with past MVs) a row's
#: fit does not explain its data and its verdicts are withheld.
WHITENESS_WITHHOLD = 0.01
#: The break test's level (`td.break_test`): stricter than the others, because the
#: changes it must catch are the large ones, and a withheld row costs a day's verdicts.
BREAK_WITHHOLD = 1e-3
#: The same for the integrating channels' gains: stricter again, because the regressor (the
#: integral of an MV the loop moves) is not stationary and the χ² reference holds only
#: roughly. Measured on the mill's matched JT row (24 h, realistic noise, dither): 3 of 100
#: days below 1e-3, none below 2.5e-5; an integrating gain ×0.8 or ×1.2 from half way
#: gives p < 1e-5 on 19 of 20 days (JT/MFO) and 20 of 20 (SLEV/SFW).
BREAK_WITHHOLD_INTEGRATING = 1e-5


def _misfit(model, i: int, rf: td.RowFit, notes: list[str]) -> str:
    """Why a row's model does not explain its data, and its intervals cannot be trusted:
    residuals not white (Ljung–Box), correlated with past MVs, a mode the element form
    cannot hold (`td.form_test`), an MV the model omits, a break within the record; empty
    when none is (the note for the report goes to ``notes``)."""
    exact = rf.sigma <= 1e-6 * model.outputs[i].range  # noise-free data: below any sensor
    if exact:
        return ""
    why = []
    p, q = rf.ljung_box_p, rf.input_correlation_p
    if math.isfinite(p) and p < WHITENESS_WITHHOLD:
        why.append(f"residuals not white (Ljung–Box p = {p:.2g}, AR({rf.ar.size - 1}) noise)")
    if math.isfinite(q) and q < WHITENESS_WITHHOLD:
        why.append(f"residuals correlate with past MVs (p = {q:.2g})")
    f = rf.form_p
    if math.isfinite(f) and f < WHITENESS_WITHHOLD:
        why.append(f"a channel's response has a faster mode than its element holds (p = {f:.2g})")
    missing = [model.inputs[j].name for j, p in rf.omitted_p.items() if p < WHITENESS_WITHHOLD]
    if missing:
        p = min(rf.omitted_p.values())
        names = ", ".join(f"{model.outputs[i].name}/{m}" for m in missing)
        why.append(
            f"the CV responds to {', '.join(missing)}, from which the model gives it no channel "
            f"(a score test, p = {p:.2g}): the row's channels would absorb it; add {names} "
            "(`mpmkit identify`) and diagnose again"
        )
    levels = ((rf.break_p, BREAK_WITHHOLD), (rf.break_integrating_p, BREAK_WITHHOLD_INTEGRATING))
    fired = [b for b, level in levels if math.isfinite(b) and b < level]
    if fired:
        why.append(
            f"the plant, or an unmeasured disturbance, changed within the record (a break "
            f"test, p = {min(fired):.2g}: its ratios "
            "would average the plant before and after; `mpmkit monitor` finds when)"
        )
    if not why:
        return ""
    reason = " and ".join(why) + ": the fit does not explain the data"
    notes.append(f"row {model.outputs[i].name}: {reason}; its verdicts are withheld")
    return reason


def _noise_dependence(rf: td.RowFit, excited: bool) -> str:
    """Why a row's fit rests on its noise model: the plausible noise models disagree, or no
    set-point moves and the noise is coloured (the closed-loop direct method is then
    consistent only with the exact noise model); empty when it does not."""
    why = rf.noise_sensitive
    if not why and not excited and rf.ar.size > 1:
        why = (
            f"no set-point moves and the noise is coloured (AR({rf.ar.size - 1})): in closed "
            "loop the fit then rests on the noise model alone"
        )
    return why


def _setpoints_move(prep: _Prepared) -> bool:
    """Whether any recorded set-point moves (external excitation of the closed loop)."""
    dr = prep.record.dr
    if dr is None:
        return False
    r = np.concatenate([dr[s][prep.skip :] for s in prep.segments])
    ranges = np.array([v.range for v in prep.model.outputs])
    return bool(np.any(np.std(r, axis=0) > 1e-9 * ranges))


def _channel_edge(edge: td.EdgeCost | None, c: int):
    """Channel ``c``'s edge cost (kind, ratio) → σ², or None without one."""
    if edge is None:
        return None
    return lambda kind, value: edge(c, kind, value)


def _row_dict(model: ProcessModel, i: int, rf: td.RowFit) -> dict:
    return {
        "output": model.outputs[i].name,
        "noise_sigma": rf.sigma,
        "noise_model": f"AR({rf.ar.size - 1})",
        "ar": [float(a) for a in rf.ar],
        "ljung_box_p": _finite(rf.ljung_box_p),
        "input_correlation_p": _finite(rf.input_correlation_p),
        "form_p": _finite(rf.form_p),
        "break_p": _finite(rf.break_p),
        "break_integrating_p": _finite(rf.break_integrating_p),
        "omitted_p": {model.inputs[j].name: p for j, p in rf.omitted_p.items()} or None,
        "noise_model_sensitive": rf.noise_sensitive or None,
        "n_samples": rf.n_cost,
    }


def _omega_grid(n: int, ts: float, points: int = 400) -> np.ndarray:
    """Log-spaced frequencies from the record's resolution to 0.9 × Nyquist (rad/unit)."""
    return np.geomspace(2 * math.pi / (n * ts), 0.9 * math.pi / ts, points)


def _fitted_curves(model, fits, omega: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Π(ω; p̂) = G(p̂)/Ĝ per channel and its pointwise standard error (delta method)."""
    n_out, n_in = model.G.shape
    Pi = np.full((n_out, n_in, omega.size), np.nan + 0j)
    se = np.full((n_out, n_in, omega.size), np.nan)
    for i, j, e in model.G:
        f = fits[i][j]
        if e is None or f is None or not math.isfinite(f.rho) or f.rho == 0:
            continue  # no fit, or a fitted gain of exactly 0: no plant to draw
        p = np.array([f.rho, f.alpha_p, f.dtheta])
        Pi[i, j] = ratio_response(e, omega, ts, *p)
        steps = np.maximum(1e-6 * np.abs(p), [1e-9, 1e-9, 1e-4 * ts])
        grads = []
        for k in range(3):
            q = p.copy()
            q[k] += steps[k]
            grads.append((ratio_response(e, omega, ts, *q) - Pi[i, j]) / steps[k])
        g = np.array(grads)  # (3, n_f) complex
        cov = np.nan_to_num(f.cov)
        var = np.einsum("kf,kl,lf->f", g.real, cov, g.real)
        var += np.einsum("kf,kl,lf->f", g.imag, cov, g.imag)
        se[i, j] = np.sqrt(np.maximum(var, 0.0))
    return Pi, se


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


def _spectral_stack(prep: _Prepared) -> tuple[list[np.ndarray], _Signals]:
    """Per segment: the model run from rest on the recorded MVs (eq. 10), y and the moving r."""
    model, rec = prep.model, prep.record
    n_out, n_in = model.G.shape
    ts, k0 = model.sample_time, prep.skip
    dr = rec.dr
    moving_r: list[int] = []
    if dr is not None:
        r_all = np.concatenate([dr[s][k0:] for s in prep.segments])
        moving_r = [i for i in range(n_out) if np.std(r_all[:, i]) > 1e-9 * model.outputs[i].range]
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


def _estimate_spectral(prep: _Prepared, settings: PMRSettings) -> PMRResult:
    """Stage 2 (spectral): Welch cross-spectra, per-row ratio estimate, fit per channel."""
    model = prep.model
    ts, tol = model.sample_time, settings.tolerances
    n_out, n_in = model.G.shape
    notes = list(prep.notes)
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
    spectra = cross_spectral_matrix(parts, fs=1.0 / ts, nperseg=nperseg)
    share, expected, share_limit = _stationary_share(spectra, settings)
    omega = spectra.omega
    nf = omega.size
    out = {
        "Pi": np.full((n_out, n_in, nf), np.nan + 0j),
        "se": np.full((n_out, n_in, nf), np.nan),
        "pcoh": np.full((n_out, n_in, nf), np.nan),
        "mcoh": np.zeros((n_out, nf)),
        "coherent": np.zeros((n_out, nf), dtype=bool),
    }
    fits, used = [], set()
    for i in range(n_out):
        row_fits: list[ChannelFit | None] = [None] * n_in
        cols = _row_columns(prep, i)
        if cols:
            est = _row_estimator(settings, sig, cols, model, i)
            used.add(est)
            estimates = _spectral_row(prep, settings, spectra, sig, i, cols, est, out, notes)
            direct = ""
            if est == "direct" and settings.estimator in ("auto", "spectral"):
                notes.append(_fallback_reason(prep, sig, i, cols))
                direct = "direct spectral estimate (eq. 17)"
            elif est == "direct" and i == 0:
                notes.append(
                    "the direct spectral estimate (eq. 17), as asked: in closed loop the "
                    "noise fed back through the controller biases it, by an amount the data "
                    "cannot bound; its verdicts hold for open-loop or noise-free data"
                )
            for c, j in enumerate(cols):
                k = sig.yhat(i, j)
                still = ""
                if share[k] > share_limit:
                    still = (
                        f"excitation not stationary: one of {spectra.n_averages} segments "
                        f"holds {share[k]:.0%} of the power of ŷ_{model.outputs[i].name},"
                        f"{model.inputs[j].name} (stationary: {expected:.0%}); PMR needs "
                        "broadband excitation such as set-point dither"
                    )
                el = model.G[i, j]
                ev = Evidence(el, tol, ts, True, direct=direct, nonstationary=still)
                row_fits[j] = apply_gates(judge(el, estimates[c], tol, ts), ev)
        _still_fits(prep, i, row_fits)
        fits.append(row_fits)
    return PMRResult(
        model=model,
        omega=omega,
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
        n_samples=n,
        warnings=tuple(notes),
    )


def _fallback_reason(prep: _Prepared, sig: _Signals, i: int, cols) -> str:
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


def _spectral_row(prep, settings, spectra, sig, i, cols, est, out, notes) -> list:
    """The ratio estimate of row i over its coherent band and the fit of each channel
    (a `ChannelEstimate` per column of ``cols``)."""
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
        notes.append(
            f"row {model.outputs[i].name}: only {int(band.sum())} coherent frequencies "
            f"(multiple coherence ≥ {settings.coherence_min})"
        )
    return estimates
