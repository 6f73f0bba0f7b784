"""The Cramér–Rao bound of the channel parameters: what the data could decide at best.

For simulated data the plant is known. The inverse Fisher information of the time-domain
output-error fit at the true plant, on the recorded MVs and with the true (white) noise
level, bounds the variance of every unbiased estimate of (ρ, α_p, Δθ). A verdict is
*decidable* when the bound's interval centred on the truth clears its tolerance: its
half-width z·σ_CR is smaller than the distance from the true value to the nearest
tolerance edge, z of the direction level for a true direction and of the ``none`` level
for a value within tolerance (the rules of `Tolerances`). The share of decidable verdicts
is the limit an estimator is measured against (a perfect estimator decides about that many;
no estimator decides more).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpmkit.data import Record
from mpmkit.detection import _time_domain as td
from mpmkit.detection._verdicts import Tolerances, pole_limit, static_gain_ratio
from mpmkit.errors import SettingsError
from mpmkit.models import ProcessModel

__all__ = ["ChannelBound", "cramer_rao_bound"]


@dataclass(frozen=True)
class ChannelBound:
    """The bound of one channel: true values, their Cramér–Rao standard deviations, and
    whether each parameter's verdict is decidable.

    ``gain``: K_p/K_m (integrator-gain ratio when integrating); ``dynamics``: τ_p/τ_m (the
    plant pole α_p when integrating); ``delay``: θ_p − θ_m (model time unit).
    """

    output: str
    input: str
    integrating: bool
    gain: float
    gain_sd: float
    dynamics: float
    dynamics_sd: float
    delay: float
    delay_sd: float
    decidable: dict[str, bool]

    def to_dict(self) -> dict:
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in self.__dict__.items()
        }


def cramer_rao_bound(
    record: Record,
    plant: ProcessModel,
    noise: dict[str, float],
    tolerances: Tolerances | None = None,
) -> list[ChannelBound]:
    """Cramér–Rao bound of every channel of ``record.model`` at the true ``plant``.

    Parameters
    ----------
    record : Record
        The recorded MVs (the excitation the bound is for) and the controller's model.
    plant : ProcessModel
        The true plant, with the model's variables and element form.
    noise : dict
        White measurement-noise standard deviation per CV (model units); a CV without
        noise gets an infinite Fisher information and is left out.
    tolerances : Tolerances, optional
        Verdict tolerances and confidence level.

    Returns
    -------
    list of ChannelBound
        One per channel of the model, row by row.
    """
    tol = tolerances or Tolerances()
    model = record.model
    ts = model.sample_time
    if plant.G.shape != model.G.shape:
        raise SettingsError(
            f"plant has shape {plant.G.shape}, the model {model.G.shape}", parameter="plant"
        )
    segs = record.segment_slices()
    longest = max(s.stop - (s.start or 0) for s in segs)
    w_low = 2 * math.pi / (longest * ts)
    out = []
    for i, yv in enumerate(model.outputs):
        sigma = float(noise.get(yv.name, 0.0))
        cols = [j for j in range(model.G.shape[1]) if model.G[i, j] is not None]
        if sigma <= 0 or not cols:
            continue
        els = [model.G[i, j] for j in cols]
        true = [plant.G[i, j] for j in cols]
        integ = [e.alpha < tol.pole * w_low for e in els]
        data = td.RowData([record.du[s] for s in segs], [record.dy[s, i] for s in segs], 0)
        cov = td.row_fisher(true, els, cols, data, ts, integ, sigma)
        for c, j in enumerate(cols):
            out.append(
                _channel(yv.name, model.inputs[j].name, els[c], true[c], cov[c], integ[c], ts, tol)
            )
    return out


def _channel(out_name, in_name, e, p, cov, integrating, ts, tol) -> ChannelBound:
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    rho = p.k / e.k
    if integrating:
        g, g_sd = rho, sd[0]
        dyn, dyn_sd = p.alpha, sd[1]
        limit = pole_limit(ts, tol)
        z = tol.z_direction if p.alpha > limit else tol.z
        dyn_ok = bool(z * dyn_sd < abs(limit - p.alpha))
    else:
        g, g_sd = static_gain_ratio(e.alpha, rho, p.alpha, cov)
        dyn = e.alpha / p.alpha
        dyn_sd = dyn * sd[1] / p.alpha
        dyn_ok = _decidable(dyn, dyn_sd, 1.0, tol.time_constant, tol)
    dth = p.theta - e.theta
    decidable = {
        "gain": _decidable(g, g_sd, 1.0, tol.gain, tol),
        "dynamics": dyn_ok,
        "delay": _decidable(dth, float(sd[2]), 0.0, tol.delay_samples * ts, tol),
    }
    return ChannelBound(
        out_name, in_name, integrating, g, g_sd, dyn, dyn_sd, dth, float(sd[2]), decidable
    )


def _decidable(value: float, sd: float, center: float, tol_abs: float, tol: Tolerances) -> bool:
    """The bound's interval centred on the truth clears the tolerance: at the direction
    level for a true direction, at the ``none`` level for a value within tolerance."""
    inside = abs(value - center) <= tol_abs
    z = tol.z if inside else tol.z_direction
    gap = min(abs(value - (center - tol_abs)), abs(value - (center + tol_abs)))
    return bool(z * sd < gap)
