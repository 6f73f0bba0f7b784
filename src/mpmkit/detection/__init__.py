"""Mismatch detection: spectral core, plant-model ratio, parametric fit and verdicts."""

from mpmkit.detection._bound import (
    ChannelBound,
    bound_from_information,
    cramer_rao_bound,
    decidable_verdicts,
    expected_verdicts,
    parameter_gradients,
    row_information,
    score_verdicts,
)
from mpmkit.detection._correct import corrected_model, corrected_model_toml
from mpmkit.detection._fit import fit_channel
from mpmkit.detection._pcc import (
    PCCResult,
    PCCSettings,
    partial_correlation,
    partial_cross_correlation,
)
from mpmkit.detection._plots import plot_pcc, plot_pmr
from mpmkit.detection._pmr import (
    ESTIMATE_KEYS,
    ESTIMATORS,
    MismatchWarning,
    PMRResult,
    PMRSettings,
    estimate_pmr,
)
from mpmkit.detection._spectral import (
    CrossSpectra,
    coherence,
    conditioned_spectra,
    cross_spectral_matrix,
    multiple_coherence,
    partial_coherence,
    regression_frf,
)
from mpmkit.detection._summary import Summary, comparison_summary
from mpmkit.detection._time_domain import RowData, RowFit, ar_fit, fit_row
from mpmkit.detection._verdicts import (
    ChannelFit,
    Tolerances,
    Verdict,
    delay_verdict,
    gain_verdict,
    mismatch_of,
    pole_limit,
    time_constant_verdict,
)

__all__ = [
    "ESTIMATE_KEYS",
    "ESTIMATORS",
    "ChannelBound",
    "ChannelFit",
    "CrossSpectra",
    "MismatchWarning",
    "PCCResult",
    "PCCSettings",
    "PMRResult",
    "PMRSettings",
    "RowData",
    "RowFit",
    "Summary",
    "Tolerances",
    "Verdict",
    "ar_fit",
    "bound_from_information",
    "coherence",
    "comparison_summary",
    "conditioned_spectra",
    "corrected_model",
    "corrected_model_toml",
    "cramer_rao_bound",
    "cross_spectral_matrix",
    "decidable_verdicts",
    "delay_verdict",
    "estimate_pmr",
    "expected_verdicts",
    "fit_channel",
    "fit_row",
    "gain_verdict",
    "mismatch_of",
    "multiple_coherence",
    "parameter_gradients",
    "partial_coherence",
    "partial_correlation",
    "partial_cross_correlation",
    "plot_pcc",
    "plot_pmr",
    "pole_limit",
    "regression_frf",
    "row_information",
    "score_verdicts",
    "time_constant_verdict",
]
