"""Tolerances from the controller: per channel and parameter, the plant deviation at which
the MPC's own cost on its operating profile rises by the chosen share, or the loop loses
stability, in each direction.

For each channel, parameter (`mpmkit.relevance._channels.PARTS`) and direction the search
walks outward from the model's value over a coarse scan (ratios 1.1 … 30 and their inverses,
delays 0.5 … 40 samples, integrating channels' plant poles up to 10 / (N_P·T_s)), stops at
the first point that is unstable or costs more than the threshold, and bisects the bracket
(10 halvings). The edge's ``kind`` says what lies beyond it:

- ``loss``: the cost rises past the threshold;
- ``unstable``: the loop loses stability within 5 % (0.25 sample) beyond the edge: a cliff;
- ``limit``: nothing in the search range costs the threshold; the edge is the range's end
  (or the physical limit: no delay below zero).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpmkit.relevance._channels import PARTS, changed, replace_element
from mpmkit.relevance._loop import LinearController, spectral_radius

__all__ = ["ChannelTolerance", "Edge", "channel_edges"]

_UP = (1.1, 1.25, 1.5, 2.0, 3.0, 5.0, 10.0, 30.0)
_DELAYS = (0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 40.0)
_POLES = (1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0, 3.0, 10.0)
_HALVINGS = 10
_CLIFF_RATIO, _CLIFF_SAMPLES = 1.05, 0.25


@dataclass(frozen=True)
class Edge:
    """One side of a band: the parameter's value there and what lies beyond (``loss``,
    ``unstable`` or ``limit``); for ``unstable``, ``efold``: the samples in which the
    loop's growing mode e-folds just beyond the edge (a slow drift or a fast blow-up).

    Examples
    --------
    >>> Edge(1.4, "loss").to_dict()
    {'value': 1.4, 'kind': 'loss'}
    >>> Edge(1.2, "unstable", 8000.0).to_dict()["efold_samples"]
    8000.0
    """

    value: float
    kind: str
    efold: float = math.nan

    def to_dict(self) -> dict:
        d = {"value": float(self.value), "kind": self.kind}
        if math.isfinite(self.efold):
            d["efold_samples"] = float(self.efold)
        return d


@dataclass(frozen=True)
class ChannelTolerance:
    """A channel's control-relevant band of each parameter: (lower edge, upper edge).

    ``gain`` and ``dynamics`` are ratios (an integrating channel's ``dynamics``: the plant
    pole, 1/time unit), ``delay`` is in samples.

    Examples
    --------
    >>> c = ChannelTolerance("XB", "S", False, (Edge(0.84, "loss"), Edge(1.27, "loss")),
    ...                      (Edge(0.74, "loss"), Edge(1.24, "loss")),
    ...                      (Edge(-1.4, "loss"), Edge(0.58, "unstable", 900.0)))
    >>> c.band("gain"), c.to_dict()["delay"]["high"]["kind"]
    ((0.84, 1.27), 'unstable')
    """

    output: str
    input: str
    integrating: bool
    gain: tuple[Edge, Edge]
    dynamics: tuple[Edge, Edge]
    delay: tuple[Edge, Edge]

    def band(self, part: str) -> tuple[float, float]:
        lo, hi = getattr(self, part)
        return (lo.value, hi.value)

    def to_dict(self) -> dict:
        return {
            "output": self.output,
            "input": self.input,
            "integrating": self.integrating,
            **{
                p: {"low": getattr(self, p)[0].to_dict(), "high": getattr(self, p)[1].to_dict()}
                for p in PARTS
            },
        }


class _Channel:
    """The cost and stability of the loop with channel (i, j) changed."""

    def __init__(self, lc: LinearController, P0, shaping, J0, i, j, integrating):
        self.lc, self.P0, self.shaping, self.J0 = lc, P0, shaping, J0
        self.i, self.j, self.integrating = i, j, integrating
        self.element = lc.model.G[i, j]
        self.N = lc.nominal_gain(P0)

    def plant(self, part: str, value: float):
        ts = self.lc.model.sample_time
        return changed(self.element, part, value, self.integrating, ts)

    def rise(self, part: str, values) -> tuple[np.ndarray, np.ndarray]:
        """Relative cost rise and stability at each of ``values``."""
        P = np.repeat(self.P0[None], len(values), axis=0)
        plants = [self.plant(part, v) for v in values]
        for n, el in enumerate(plants):
            P[n, :, self.i, self.j] = self.lc.channel_response(el)
        J = self.lc.cost(P, *self.shaping)
        ij = (self.i, self.j)
        stable = np.array(
            [self.lc.stable_with({ij: el}, P[n], self.P0, self.N) for n, el in enumerate(plants)]
        )
        return J / self.J0 - 1.0, stable


def _scan(part, integrating, element, ts, horizon, sign) -> tuple[list[float], float, bool]:
    """Scan points outward, the nominal value, and whether the axis is logarithmic."""
    if part == "delay":
        pts = [sign * d for d in _DELAYS]
        if sign < 0:
            floor = -element.theta / ts
            pts = [p for p in pts if p > floor] + [floor]
            if floor == 0.0:
                pts = []
        return pts, 0.0, False
    if part == "dynamics" and integrating:
        if sign < 0:
            return [], element.alpha, False
        return [c / (horizon * ts) for c in _POLES], element.alpha, True
    return [u**sign for u in _UP], 1.0, True


def _edge(ch: _Channel, part: str, sign: int, threshold: float, horizon: int) -> Edge:
    ts = ch.lc.model.sample_time
    pts, nominal, log = _scan(part, ch.integrating, ch.element, ts, horizon, sign)
    if not pts:
        return Edge(nominal, "limit")
    rise, stable = ch.rise(part, pts)
    bad = np.flatnonzero(~stable | (rise >= threshold))
    if bad.size == 0:
        return Edge(pts[-1], "limit")
    k = int(bad[0])
    good = nominal if k == 0 else pts[k - 1]
    worse = pts[k]
    if log and good == 0.0:
        good = worse * 1e-3
    for _ in range(_HALVINGS):
        mid = math.sqrt(good * worse) if log else 0.5 * (good + worse)
        r, s = ch.rise(part, [mid])
        if s[0] and r[0] < threshold:
            good = mid
        else:
            worse = mid
    beyond = good * _CLIFF_RATIO**sign if log else good + sign * _CLIFF_SAMPLES
    if part == "dynamics" and ch.integrating:
        beyond = good * _CLIFF_RATIO
    _, s = ch.rise(part, [beyond])
    if s[0]:
        return Edge(good, "loss")
    G = replace_element(ch.lc.model.G, ch.i, ch.j, ch.plant(part, beyond))
    rad = spectral_radius(ch.lc, G)
    return Edge(good, "unstable", 1.0 / math.log(rad) if rad > 1 else math.inf)


def channel_edges(
    lc: LinearController,
    P0: np.ndarray,
    shaping,
    J0: float,
    ij: tuple[int, int],
    integrating: bool,
    threshold: float,
) -> ChannelTolerance:
    """Both edges of every parameter of channel ``ij``."""
    i, j = ij
    ch = _Channel(lc, P0, shaping, J0, i, j, integrating)
    horizon = lc.mpc.tuning.horizon
    edges = {p: tuple(_edge(ch, p, s, threshold, horizon) for s in (-1, 1)) for p in PARTS}
    m = lc.model
    return ChannelTolerance(m.outputs[i].name, m.inputs[j].name, integrating, **edges)
