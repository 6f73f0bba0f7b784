"""Time-domain estimate of the plant-model ratio: a prediction-error fit of each CV row.

For CV row i the plant is taken to have the model's element form on every channel,

    y_i(n) − op_i = Σ_j g_ij(p_ij) u_j(n) + c_s + H_i(q) e_i(n),

g_ij = ρ_ij k_ij e^{−(θ_ij + Δθ_ij)s}/(s + α_p,ij), fitted to the **recorded** MVs (the
"direct method" of closed-loop identification). Each element is discretised exactly by
`Element.discretize` (ZOH with fractional delay), so every channel holds at least one
sample of delay and the fit is consistent in closed loop when the noise model H_i is right
(Ljung, *System Identification*, 2nd ed., §13.4). H_i = 1/A_i(q) is an autoregression
whose order an information criterion (BIC) chooses from the residuals; the fit then
minimises Σ (A_i(q) ε)² (iterated prefiltering), and a Ljung–Box test checks that what is
left is white. c_s is one constant per gap-free segment (the integrators' initial states).

The parameters map onto the ratio of paper eq. 11,

    Π_ij(ω) = g_ij / ĝ_ij = ρ (jω + α)/(jω + α_p) e^{−jωΔθ},

so the Table 2 verdicts are tests on K_p/K_m = ρ α/α_p, τ_p/τ_m = α/α_p and Δθ, the same
as for the spectral estimate. Intervals: gain and time constant from the Gauss–Newton
curvature with the residual variance, or from the profile likelihood where that curvature
says the ratio is too weakly estimated to trust it (`timedomain._profiles`); delays from the
profile likelihood (never a Wald interval: the cost has kinks at whole samples and a bound
at θ_p = 0).

Modules by concern: `_linalg` (least squares, curvature), `_model` (the row model),
`_noise` (the AR noise model), `_checks` (residual tests), `_optimize` (minimising the
cost), `_intervals` (delay profiles), `_profiles` (ratio profiles), `_information` (Fisher
information), `_fit` (the fit of one row).
"""

from mpmkit.detection.timedomain._checks import (
    break_test,
    form_test,
    input_correlation,
    ljung_box,
    omitted_test,
)
from mpmkit.detection.timedomain._estimate import estimate_time
from mpmkit.detection.timedomain._fit import (
    DEFAULT_Z,
    EdgeCost,
    RowFit,
    fit_row,
    fit_row_with_edges,
)
from mpmkit.detection.timedomain._information import (
    information_covariance,
    row_fisher,
    row_sensitivity,
)
from mpmkit.detection.timedomain._linalg import (
    crossing,
    inverse_curvature,
    inverse_information,
    lstsq,
    pinv_solve,
    qr_lstsq,
    solve_gram,
)
from mpmkit.detection.timedomain._model import (
    RowData,
    RowModel,
    delay_grid_size,
    mode_response,
    response,
)
from mpmkit.detection.timedomain._noise import AR_MAX_ORDER, ar_fit
from mpmkit.detection.timedomain._profiles import edge_cost

__all__ = [
    "AR_MAX_ORDER",
    "DEFAULT_Z",
    "EdgeCost",
    "RowData",
    "RowFit",
    "RowModel",
    "ar_fit",
    "break_test",
    "crossing",
    "delay_grid_size",
    "edge_cost",
    "estimate_time",
    "fit_row",
    "fit_row_with_edges",
    "form_test",
    "information_covariance",
    "input_correlation",
    "inverse_curvature",
    "inverse_information",
    "ljung_box",
    "lstsq",
    "mode_response",
    "omitted_test",
    "pinv_solve",
    "qr_lstsq",
    "response",
    "row_fisher",
    "row_sensitivity",
    "solve_gram",
]
