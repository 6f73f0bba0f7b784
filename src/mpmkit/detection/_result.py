"""The result of the plant-model ratio estimate and its settings: `PMRSettings`, `PMRResult`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from mpmkit.detection._estimators import DEFAULT_ESTIMATOR, ESTIMATORS, Estimator
from mpmkit.detection._verdicts import ChannelFit, Tolerances, pole_limit
from mpmkit.errors import SettingsError
from mpmkit.models import ProcessModel

__all__ = ["ESTIMATE_KEYS", "MismatchWarning", "PMRResult", "PMRSettings"]


class MismatchWarning(UserWarning):
    """Data that limit the diagnosis (an MV that never moves, a short record, …).

    Examples
    --------
    >>> issubclass(MismatchWarning, UserWarning)
    True
    """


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

    Examples
    --------
    >>> s = PMRSettings(estimator="spectral")
    >>> s.spectral, s.tolerances.confidence
    (True, 0.95)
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

    Examples
    --------
    >>> import warnings
    >>> import mpmkit
    >>> from mpmkit.detection import estimate_pmr
    >>> from mpmkit.models import wood_berry
    >>> record = mpmkit.simulate(wood_berry(), hours=8, seed=0)
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     result = estimate_pmr(record)
    >>> [(c["output"], c["input"], c["mismatch"]) for c in result.channels()]
    [('XD', 'R', 'yes'), ('XD', 'S', 'no'), ('XB', 'R', 'yes'), ('XB', 'S', 'yes')]
    >>> result.Pi.shape[:2], result.estimator
    ((2, 2), 'time')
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
        """One JSON-ready dict per channel of the model, in the words of `mpmkit.verdicts`."""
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
                        "band": self._band(yv.name, uv.name, fit.integrating),
                        "fit": {
                            "high_frequency_gain_ratio": finite_or_none(fit.rho),
                            "plant_pole": finite_or_none(fit.alpha_p),
                            "chi2_per_dof": finite_or_none(fit.chi2_dof),
                            "n_frequencies": fit.n_points,
                        },
                        **({"reason": fit.reason} if fit.reason else {}),
                    }
                )
        return out

    def _band(self, output: str, input: str, integrating: bool) -> dict:
        """The channel's tolerance band each parameter was judged against."""
        t = self.settings.tolerances.for_channel(output, input)
        ts = self.model.sample_time
        lo, hi = t.delay_edges(ts)
        dyn = (
            {"plant_pole_max": finite_or_none(pole_limit(ts, t))}
            if integrating
            else {"time_constant_ratio": [finite_or_none(x) for x in t.time_constant_edges]}
        )
        return {
            "gain_ratio": [finite_or_none(x) for x in t.gain_edges],
            **dyn,
            "delay_samples": [finite_or_none(lo / ts), finite_or_none(hi / ts)],
        }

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
                "name": t.name,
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


def finite_or_none(v: float) -> float | None:
    """A number for JSON: the float, or None when it is not finite.

    Returns
    -------
    float or None

    Examples
    --------
    >>> finite_or_none(1.5), finite_or_none(float("nan"))
    (1.5, None)
    """
    return float(v) if math.isfinite(v) else None


def _delay_dict(fit: ChannelFit, model: ProcessModel) -> dict:
    """Δθ in the model's time unit (named) and in samples."""
    d = fit.delay.to_dict("difference")
    ts = model.sample_time
    d["unit"] = model.time_unit
    d["difference_samples"] = None if d["difference"] is None else d["difference"] / ts
    d["ci_samples"] = [None if v is None else v / ts for v in d["ci"]]
    return d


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
