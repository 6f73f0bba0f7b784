"""The monitor's streaming filters: a model element's response to one input fed in
chunks, and the AR noise filter fed in chunks."""

from __future__ import annotations

import numpy as np
from scipy import signal

from mpmkit.models import Element

#: Relative step of the time-constant sensitivity (finite difference).
_TAU_STEP = 1e-4


#: Step of the delay sensitivity, share of a sample.
_DELAY_STEP = 1e-2


class _Stream:
    """One discrete element's response to one input, fed in chunks (`Element.discretize`
    and `DiscreteElement.filter` carried across chunk boundaries)."""

    def __init__(self, element: Element, ts: float) -> None:
        self.parts = [_Part(de) for de in element.discretize(ts).parts]

    def push(self, u: np.ndarray) -> np.ndarray:
        return sum(p.push(u) for p in self.parts)


class _Part:
    """One first-order part of a `_Stream` (a `SumElement` has several)."""

    def __init__(self, de) -> None:
        self.b, self.a = np.array([de.b0, de.b1]), np.array([1.0, -de.a])
        self.zi = np.zeros(1)
        self.tail = np.zeros(de.d + 1)

    def push(self, u: np.ndarray) -> np.ndarray:
        x, self.zi = signal.lfilter(self.b, self.a, u, zi=self.zi)
        full = np.concatenate([self.tail, x])
        self.tail = full[u.size :]
        return full[: u.size]


class _Fir:
    """An FIR filter (the AR polynomial A(q)) fed in chunks."""

    def __init__(self, taps: np.ndarray, width: int) -> None:
        self.taps = taps
        self.zi = np.zeros((taps.size - 1, width)) if taps.size > 1 else None

    def push(self, x: np.ndarray) -> np.ndarray:
        if self.zi is None:
            return x
        out, self.zi = signal.lfilter(self.taps, [1.0], x, axis=0, zi=self.zi)
        return out
