"""Fisher information of a row at given plant parameters: the covariance an experiment
would give, per channel.
"""

from __future__ import annotations

import math

import numpy as np

from mpmkit.detection.timedomain._linalg import inverse_curvature, inverse_information
from mpmkit.detection.timedomain._model import RowData, RowModel, _jacobian, _log_to_pole
from mpmkit.models import Element

__all__ = ["information_covariance", "row_fisher", "row_sensitivity"]


def _plant_theta(plant: list[Element], model: list[Element], integrating: list[bool]) -> list:
    theta = []
    for c, (p, m) in enumerate(zip(plant, model, strict=True)):
        s = p.alpha if integrating[c] else math.log(max(p.alpha, 1e-300))
        theta += [p.k / m.k, s, p.theta - m.theta]
    return theta


def _channel_blocks(cov_full: np.ndarray, plant: list[Element], integrating: list[bool]):
    """(n_cols, 3, 3) covariances of (ρ, α_p, Δθ) from those of (ρ, s, Δθ)."""
    nc = len(plant)
    out = np.zeros((nc, 3, 3))
    for c in range(nc):
        blk = cov_full[3 * c : 3 * c + 3, 3 * c : 3 * c + 3]
        if not integrating[c]:
            blk = _log_to_pole(blk, plant[c].alpha)
        out[c] = blk
    return out


def row_fisher(
    plant: list[Element],
    model: list[Element],
    cols: list[int],
    data: RowData,
    ts: float,
    integrating: list[bool],
    sigma: float,
) -> np.ndarray:
    """Cramér–Rao bound of (ρ, α_p, Δθ) per channel at the true plant, white noise σ.

    The inverse Fisher information σ² (JᵀJ)⁻¹ of the row's output-error fit, with J the
    sensitivity of the prediction to every parameter at the plant's values on the
    recorded MVs; returns (n_cols, 3, 3) covariances.

    Returns
    -------
    (n_cols, 3, 3) array
        Per channel the bound on the covariance of (ρ, α_p, Δθ).

    Examples
    --------
    >>> from mpmkit.detection.timedomain._model import _example_row, _jacobian
    >>> model, theta = _example_row()
    >>> J, r = _jacobian(model, theta), model.residual_full(theta)
    >>> e, data = model.el[0], model.data
    >>> row_fisher([e], [e], [0], data, 1.0, [False], 0.1).shape
    (1, 3, 3)
    """
    rm = RowModel(model, cols, data, ts, integrating)
    theta = np.array(_plant_theta(plant, model, integrating) + [0.0] * rm.constants.shape[1])
    J = _jacobian(rm, theta)
    return _channel_blocks(sigma**2 * inverse_curvature(J), plant, integrating)


def row_sensitivity(
    plant: list[Element],
    model: list[Element],
    cols: list[int],
    u: np.ndarray,
    ts: float,
    integrating: list[bool],
) -> np.ndarray:
    """Sensitivity (n, 3·n_cols) of the row's output-error prediction to (ρ, s, Δθ) of
    each channel at the plant's values, on MV deviations ``u`` (n, n_in) from rest.

    Each column is demeaned (the fit's constant projected out). It is linear in ``u``: the
    sensitivity of a sum of inputs is the sum of their sensitivities, so the Fisher
    information of a mix of excitations is a weighted sum of JᵀJ of each.

    Returns
    -------
    (n, 3·n_cols) array
        The sensitivity columns.

    Examples
    --------
    >>> from mpmkit.detection.timedomain._model import _example_row, _jacobian
    >>> model, theta = _example_row()
    >>> J, r = _jacobian(model, theta), model.residual_full(theta)
    >>> row_sensitivity(model.el, model.el, [0], model.data.u[0], 1.0, [False]).shape
    (400, 3)
    """
    rm = RowModel(model, cols, RowData([u], [np.zeros(len(u))], 0), ts, integrating)
    theta = np.array(_plant_theta(plant, model, integrating) + [0.0] * rm.constants.shape[1])
    J = _jacobian(rm, theta)[:, : 3 * len(cols)]
    return J - J.mean(axis=0)


def information_covariance(
    M: np.ndarray, sigma: float, plant: list[Element], integrating: list[bool]
) -> np.ndarray:
    """(n_cols, 3, 3) covariances of (ρ, α_p, Δθ) from a row's information M = Σ JᵀJ
    (`row_sensitivity`) and white noise σ: the Cramér–Rao bound σ² M⁻¹.

    Returns
    -------
    (n_cols, 3, 3) array
        Per channel the bound on the covariance of (ρ, α_p, Δθ).

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e = Element.fotd(gain=2.0, time_constant=8.0, delay=3.0)
    >>> information_covariance(np.eye(3) * 100.0, 1.0, [e], [False]).shape
    (1, 3, 3)
    """
    return _channel_blocks(sigma**2 * inverse_information(M), plant, integrating)
