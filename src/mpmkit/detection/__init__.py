"""Mismatch detection: spectral core, plant-model ratio, parametric fit and verdicts.

Layers, from the bottom: the verdict words and interval rules (`mpmkit.verdicts`); the
element-form ratio (`_ratio`); one `ChannelEstimate` per channel from either estimator
(`timedomain`, `spectral`); `judge` (`_verdicts`) turning it into Table 2 verdicts; the
gates that withhold what the data do not support, in one declared order (`_gates`); and
`estimate_pmr` (`_pmr`), which prepares the record (`_prepare`), runs one estimation path
and returns a `PMRResult` (`_result`).

Names are imported on first use (`mpmkit._lazy`): reaching `ESTIMATORS` loads no SciPy,
and `plot_pmr` is the first name that loads Matplotlib.
"""

from mpmkit._lazy import attach as _attach

__getattr__, __dir__, __all__ = _attach(
    __name__,
    {
        "._bound": (
            "ChannelBound",
            "bound_from_information",
            "cramer_rao_bound",
            "decidable_verdicts",
            "expected_verdicts",
            "parameter_gradients",
            "row_information",
            "score_verdicts",
        ),
        "._correct": (
            "corrected_model",
            "corrected_model_toml",
        ),
        "._estimate": ("ChannelEstimate",),
        "._gates": ("Evidence", "GATES", "apply_gates"),
        "._estimators": (
            "DEFAULT_ESTIMATOR",
            "ESTIMATORS",
        ),
        ".spectral._fit": ("estimate_channel", "fit_channel"),
        "._pcc": (
            "PCCResult",
            "PCCSettings",
            "partial_correlation",
            "partial_cross_correlation",
        ),
        "._plots": (
            "plot_pcc",
            "plot_pmr",
        ),
        "._pmr": ("estimate_pmr",),
        "._result": (
            "ESTIMATE_KEYS",
            "MismatchWarning",
            "PMRResult",
            "PMRSettings",
        ),
        ".spectral._core": (
            "CrossSpectra",
            "coherence",
            "conditioned_spectra",
            "cross_spectral_matrix",
            "multiple_coherence",
            "partial_coherence",
            "regression_frf",
        ),
        "._summary": (
            "Summary",
            "comparison_summary",
            "duration_text",
            "parameter_cells",
        ),
        ".timedomain": (
            "AR_MAX_ORDER",
            "RowData",
            "RowFit",
            "ar_fit",
            "fit_row",
        ),
        "._verdicts": (
            "ChannelFit",
            "Tolerances",
            "Verdict",
            "delay_verdict",
            "gain_verdict",
            "judge",
            "mismatch_of",
            "pole_limit",
            "time_constant_verdict",
        ),
    },
)
