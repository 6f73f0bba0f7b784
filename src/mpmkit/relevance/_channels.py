"""One channel of the plant changed: the parameters a tolerance is stated in, and the plant.

Each channel's deviation is stated as the diagnosis states it (paper eq. 11, Table 2):

- ``gain``: the static-gain ratio K_p/K_m (an integrating channel: the integrator-gain ratio);
- ``dynamics``: the time-constant ratio τ_p/τ_m with the static gain kept (an integrating
  channel: the plant pole α_p, 1/time unit, with the integrator gain kept);
- ``delay``: θ_p − θ_m in samples.
"""

from __future__ import annotations

import math

from mpmkit.models import Element, ProcessModel, TransferMatrix

__all__ = ["NOMINAL", "PARTS", "changed", "integrating_channels", "replace_element"]

PARTS = ("gain", "dynamics", "delay")

#: A channel's parameters unchanged.
NOMINAL = {"gain": 1.0, "dynamics": None, "delay": 0.0}

#: Without a record, a model pole below this share of 2π / (10 000 samples) is read as an
#: integrator (the diagnosis's rule, `Tolerances.pole`, for a record of that length).
_POLE_SHARE = 0.1
_REFERENCE_SAMPLES = 10_000


def integrating_channels(model: ProcessModel) -> dict[tuple[int, int], bool]:
    """Which channels are judged as integrating, for a model without a record."""
    w_low = 2 * math.pi / (_REFERENCE_SAMPLES * model.sample_time)
    return {(i, j): e.alpha < _POLE_SHARE * w_low for i, j, e in model.G if e is not None}


def changed(element: Element, part: str, value: float, integrating: bool, ts: float) -> Element:
    """``element`` with one parameter set to ``value`` (see the module's parameters).

    Returns
    -------
    Element
        The changed element (``gain``: the static gain × value at the same dynamics;
        ``dynamics``: the time constant × value at the same static gain, or an integrating
        channel's plant pole = value; ``delay``: value samples of ``ts`` more dead time).

    Examples
    --------
    >>> e = Element.fotd(2.0, 10.0, 3.0)
    >>> p = changed(e, "dynamics", 2.0, False, 1.0)
    >>> round(p.static_gain, 6), round(p.time_constant, 6)
    (2.0, 20.0)
    >>> changed(e, "delay", 1.5, False, 2.0).theta
    6.0
    """
    if part == "gain":
        return element.scaled(gain=value)
    if part == "delay":  # never below zero: the scan's floor is −θ_m, round-off aside
        floor = -min(p.theta for p in element.parts)
        return element.scaled(delay_shift=max(value * ts, floor))
    if integrating:
        if type(element) is not Element:
            raise ValueError("an integrating sum has no single plant pole to change")
        return Element(element.k, value, element.theta)
    return element.scaled(gain=1.0 / value, pole=1.0 / value)


def replace_element(G: TransferMatrix, i: int, j: int, element: Element) -> TransferMatrix:
    """``G`` with element (i, j) replaced.

    Returns
    -------
    TransferMatrix
        A new matrix; ``G`` is left as it was.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> G = wood_berry().G
    >>> H = replace_element(G, 0, 1, Element.fotd(-10.0, 21.0, 3.0))
    >>> round(H[0, 1].static_gain, 6), round(G[0, 1].static_gain, 6)
    (-10.0, -18.9)
    """
    rows = [[G[a, b] for b in range(G.shape[1])] for a in range(G.shape[0])]
    rows[i][j] = element
    return TransferMatrix(rows)
