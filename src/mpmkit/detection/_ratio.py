"""The plant-model ratio of one channel in the element form (paper eq. 11).

For a model element ĝ = k e^{-θs}/(s+α) the plant is taken to be of the same form with
k_p = ρ k, pole α_p and delay θ + Δθ, so that

    Π(ω) = g_p / ĝ = ρ (jω + α)/(jω + α_p) e^{-jωΔθ}.

Sampled data are compared with the ratio of the exact ZOH discretisations of g_p and ĝ
(equal to the continuous Π well below Nyquist, and exact for fractional delays).
"""

from __future__ import annotations

import numpy as np

from mpmkit.models import Element

__all__ = ["RatioModel", "ratio_response"]


def ratio_response(
    e: Element,
    omega: np.ndarray,
    ts: float,
    rho: float,
    alpha_p: float,
    dtheta: float,
    integrating: bool | None = None,
) -> np.ndarray:
    """Π(ω; ρ, α_p, Δθ) as the ratio of exact ZOH responses (plant over model element).

    Parameters
    ----------
    e : Element
        The model's element.
    omega : (n,) array
        Angular frequencies, rad per time unit.
    ts : float
        Sample time.
    rho, alpha_p, dtheta : float
        k_p/k_m, the plant pole and θ_p − θ_m.
    integrating : bool, optional
        Read ``alpha_p`` as the pole of an integrating channel (`Element.mismatched`).

    Returns
    -------
    (n,) complex array
        The ratio at ``omega``.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e = Element(2.0, 0.01, 30.0)
    >>> pi = ratio_response(e, np.array([1e-3, 1e-2]), 10.0, 1.5, 0.01, 0.0)
    >>> bool(np.allclose(pi, 1.5))
    True
    """
    return RatioModel(e, omega, ts, integrating)(rho, alpha_p, dtheta)


class RatioModel:
    """Π(ω; ρ, α_p, Δθ) as the ratio of exact ZOH responses, with the model's part cached.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> ratio = RatioModel(Element(2.0, 0.01, 30.0), np.array([1e-3]), 10.0)
    >>> bool(np.allclose(ratio(1.0, 0.01, 0.0), 1.0))
    True
    """

    def __init__(
        self, e: Element, omega: np.ndarray, ts: float, integrating: bool | None = None
    ) -> None:
        self.e, self.ts, self.integrating = e, ts, integrating
        self.wts = omega * ts
        self.z = np.exp(1j * self.wts)
        self.model = e.discretize(ts).freqresp(omega)

    def __call__(self, rho: float, alpha_p: float, dtheta: float) -> np.ndarray:
        e = self.e
        out = 0.0
        for d in e.mismatched(rho, alpha_p, dtheta, self.integrating).discretize(self.ts).parts:
            out = out + (d.b0 + d.b1 / self.z) * np.exp(-1j * self.wts * d.d) / (self.z - d.a)
        return out / self.model
