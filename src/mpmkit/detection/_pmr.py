"""Plant-model ratio for MIMO systems with partial cross-spectral decoupling (paper §5).

For CV row i the model is run on the **recorded** MVs, giving the per-channel outputs
ŷ_ij = Ĝ_ij u_j (paper eq. 10), and y_i = Σ_j Π_ij ŷ_ij + d_i. The decoupled ratio of
eq. 17, with Z = {ŷ_ik, k ≠ j}, equals the j-th entry of the multi-input estimate

    Π_i(ω) = S_XX(ω)⁻¹ s_Xy(ω),   X = [ŷ_i1 … ŷ_in]

(the Schur complement of S_XX), computed for all j at once (`spectral._estimate`). With
set-points recorded, the instrumented form Π_i = (S_RX)⁻¹ s_Ry stays unbiased when
measurement noise on y feeds back into u through the controller.

The default estimate is in the time domain (`mpmkit.detection.timedomain`): a
prediction-error fit of each row on the recorded MVs, which uses all the MV motion, also
the part that noise drives through the controller; Π̂(ω) is then G(p̂)/Ĝ. Both estimators
run through the same stages: prepare the record (sampling, warm-up, segments, MVs that never
move; `_prepare`), estimate each row (`timedomain._estimate`, `spectral._estimate`), judge
each channel by one set of Table 2 rules (`_verdicts.judge`) and pass it through the gates
that withhold what the data do not support (`_gates`).
"""

from __future__ import annotations

import warnings
from dataclasses import replace

from mpmkit.data import Record
from mpmkit.detection._estimators import ESTIMATORS
from mpmkit.detection._prepare import prepare_record
from mpmkit.detection._result import ESTIMATE_KEYS, MismatchWarning, PMRResult, PMRSettings
from mpmkit.detection._unit_check import hold_unit_gains
from mpmkit.detection.spectral import estimate_spectral
from mpmkit.detection.timedomain import estimate_time

__all__ = [
    "ESTIMATE_KEYS",
    "ESTIMATORS",
    "MismatchWarning",
    "PMRResult",
    "PMRSettings",
    "estimate_pmr",
]


def _with_horizon(settings: PMRSettings, record: Record) -> PMRSettings:
    """The settings with the pole tolerance's horizon resolved: ``horizon_samples`` as set,
    or when None the MPC's own prediction horizon when the record has its tuning (the
    simulator records it; a model file's ``[mpc]`` gives it), else 20 (paper eq. 1)."""
    tol = settings.tolerances
    if tol.horizon_samples is not None:
        return settings
    horizon = 20 if record.tuning is None else record.tuning.horizon
    return replace(settings, tolerances=replace(tol, horizon_samples=horizon))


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

    Examples
    --------
    >>> import warnings
    >>> import mpmkit
    >>> from mpmkit.models import wood_berry
    >>> record = mpmkit.simulate(wood_berry(), hours=8, seed=0)
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     result = estimate_pmr(record)
    >>> result.fits[0][0].gain.verdict in ("higher", "lower")
    True
    """
    settings = _with_horizon(settings or PMRSettings(), record)
    prep = prepare_record(record, settings)
    if settings.spectral:
        result = estimate_spectral(prep, settings)
    else:
        result = estimate_time(prep, settings)
    result = hold_unit_gains(result, prep.record)
    for note in result.warnings:
        warnings.warn(note, MismatchWarning, stacklevel=2)
    return result
