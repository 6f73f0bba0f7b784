"""Mismatch detection: spectral core, plant-model ratio, parametric fit and verdicts."""

from mpmkit.detection._fit import ChannelFit, Tolerances, Verdict, fit_channel
from mpmkit.detection._pmr import MismatchWarning, PMRResult, PMRSettings, estimate_pmr
from mpmkit.detection._spectral import (
    CrossSpectra,
    coherence,
    conditioned_spectra,
    cross_spectral_matrix,
    multiple_coherence,
    partial_coherence,
    regression_frf,
)

__all__ = [
    "ChannelFit",
    "CrossSpectra",
    "MismatchWarning",
    "PMRResult",
    "PMRSettings",
    "Tolerances",
    "Verdict",
    "coherence",
    "conditioned_spectra",
    "cross_spectral_matrix",
    "estimate_pmr",
    "fit_channel",
    "multiple_coherence",
    "partial_coherence",
    "regression_frf",
]
