"""The spectral estimate of the plant-model ratio: Welch cross-spectra and coherences
(`_core`), the parametric fit of one channel's ratio (`_fit`), and the estimation path of
a whole record (`_estimate`).
"""

from mpmkit.detection.spectral._core import (
    CrossSpectra,
    FRFEstimate,
    coherence,
    conditioned_spectra,
    cross_spectral_matrix,
    multiple_coherence,
    partial_coherence,
    regression_frf,
)
from mpmkit.detection.spectral._estimate import estimate_spectral
from mpmkit.detection.spectral._fit import estimate_channel, fit_channel

__all__ = [
    "CrossSpectra",
    "FRFEstimate",
    "coherence",
    "conditioned_spectra",
    "cross_spectral_matrix",
    "estimate_channel",
    "estimate_spectral",
    "fit_channel",
    "multiple_coherence",
    "partial_coherence",
    "regression_frf",
]
