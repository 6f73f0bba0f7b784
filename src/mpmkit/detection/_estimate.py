"""The one result every estimator gives per channel: `ChannelEstimate`.

The time-domain fit (`mpmkit.detection.timedomain`) and the spectral fit
(`mpmkit.detection.spectral`) both reduce a channel to the ratio parameters of paper
eq. 11, Π(ω) = ρ (jω + α)/(jω + α_p) e^{−jωΔθ}, their covariance and whatever intervals
the estimator computed itself; `mpmkit.detection.judge` turns it into Table 2 verdicts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ChannelEstimate"]


def _no_covariance() -> np.ndarray:
    return np.full((3, 3), np.nan)


@dataclass(frozen=True)
class ChannelEstimate:
    """One channel's estimated ratio parameters, their covariance and intervals.

    Parameters
    ----------
    integrating : bool
        The channel is judged as integrating: its gain as an integrator-gain ratio, its
        dynamics by the plant pole.
    rho : float
        k_p/k_m, the high-frequency gain ratio.
    alpha_p : float
        The plant pole, 1/time unit.
    dtheta : float
        θ_p − θ_m, time unit.
    cov : (3, 3) array
        Covariance of (ρ, α_p, Δθ).
    delay_ci : (float, float), optional
        An interval of Δθ at the confidence level (a profile-likelihood one); None: the
        Wald interval from ``cov``.
    delay_ci_direction : (float, float), optional
        The interval of Δθ at the direction level; None: ``delay_ci`` widened.
    gain_profile, dynamics_profile : ((float, float), (float, float)), optional
        Profile-likelihood intervals of K_p/K_m and τ_p/τ_m at the confidence level and
        at the direction level, where the estimator computed them.
    length : float
        Record length the estimate comes from (time unit), NaN when unknown.
    chi2_dof : float
        The fit's χ² per degree of freedom (NaN where it has none).
    n_points : int
        The number of points fitted (frequencies, or samples of the cost).
    missing : str
        Why there is no estimate (an MV that never moves, too few coherent frequencies);
        empty for an estimate.

    Examples
    --------
    >>> import numpy as np
    >>> e = ChannelEstimate(False, 1.2, 0.1, 0.0, np.eye(3) * 1e-4, length=1e4)
    >>> e.rho, e.missing
    (1.2, '')
    >>> ChannelEstimate.none(False, "MV never moves").missing
    'MV never moves'
    """

    integrating: bool
    rho: float = math.nan
    alpha_p: float = math.nan
    dtheta: float = math.nan
    cov: np.ndarray = field(default_factory=_no_covariance)
    delay_ci: tuple[float, float] | None = None
    delay_ci_direction: tuple[float, float] | None = None
    gain_profile: tuple | None = None
    dynamics_profile: tuple | None = None
    length: float = math.nan
    chi2_dof: float = math.nan
    n_points: int = 0
    missing: str = ""

    @classmethod
    def none(cls, integrating: bool, reason: str) -> ChannelEstimate:
        """No estimate, and why.

        Returns
        -------
        ChannelEstimate
            NaN parameters with ``missing`` set to ``reason``.
        """
        return cls(integrating, missing=reason)
