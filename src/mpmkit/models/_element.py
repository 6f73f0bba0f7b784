"""First-order transfer-function elements with dead time, and their exact ZOH discretisation.

Every element is held in the paper's form (eq. 2b)

    g(s) = k e^{-θ s} / (s + α),      α ≥ 0,

which covers the three forms the project needs: the paper's k/(s+α) (including the
near-integrators α = 1e-6 of eq. 2c), the first-order-plus-dead-time K/(τs+1)
(k = K/τ, α = 1/τ) and the pure integrator k/s (α = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpmkit.errors import ModelError
from mpmkit.limits import MAGNITUDE, MAX_DELAY_SAMPLES

__all__ = ["DiscreteElement", "Element"]

#: Fractions of a sample closer than this to a whole number are snapped to it.
_FRACTION_SNAP = 1e-9


def _finite(name: str, value: float) -> float:
    if isinstance(value, bool):
        raise ModelError(f"{name}={value!r} must be a number, not a boolean")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name}={value!r} is not a number") from None
    if not math.isfinite(value):
        raise ModelError(f"{name}={value!r} must be finite")
    if abs(value) > MAGNITUDE or 0.0 < abs(value) < 1.0 / MAGNITUDE:
        raise ModelError(
            f"{name}={value!r} is out of range: magnitudes from {1 / MAGNITUDE:g} to "
            f"{MAGNITUDE:g} (or 0 where allowed)"
        )
    return value


@dataclass(frozen=True)
class Element:
    """One transfer-function element ``k e^{-θs} / (s + α)``.

    Parameters
    ----------
    k : float
        High-frequency gain (for an integrator, the integrator gain), output unit per input
        unit per time unit. Must be finite and non-zero.
    alpha : float
        Pole magnitude α ≥ 0 in 1/time unit; α = 0 is a pure integrator.
    theta : float
        Dead time θ ≥ 0 in the time unit.
    """

    k: float
    alpha: float = 0.0
    theta: float = 0.0

    def __post_init__(self) -> None:
        k = _finite("k", self.k)
        alpha = _finite("alpha", self.alpha)
        theta = _finite("theta", self.theta)
        if k == 0.0:
            raise ModelError("k=0 is not an element; leave the channel out instead")
        if alpha < 0.0:
            raise ModelError(f"alpha={alpha!r} must be >= 0 (an unstable pole is not supported)")
        if theta < 0.0:
            raise ModelError(f"theta={theta!r} must be >= 0 (a delay cannot be negative)")
        object.__setattr__(self, "k", k)
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "theta", theta)

    # -- alternative constructors -------------------------------------------------------
    @classmethod
    def fotd(cls, gain: float, time_constant: float, delay: float = 0.0) -> Element:
        """First-order plus dead time ``K e^{-θs} / (τs + 1)``."""
        tau = _finite("time_constant", time_constant)
        if tau <= 0.0:
            raise ModelError(f"time_constant={tau!r} must be > 0")
        return cls(k=_finite("gain", gain) / tau, alpha=1.0 / tau, theta=delay)

    @classmethod
    def integrator(cls, k: float, delay: float = 0.0) -> Element:
        """Pure integrator ``k e^{-θs} / s``."""
        return cls(k=k, alpha=0.0, theta=delay)

    @classmethod
    def fitted(cls, k: float, alpha: float, theta: float) -> Element:
        """The element of fitted numbers, which may leave the element's domain at its
        edges: a pole below 1e-100 (negative, or an α ≥ 0 sliding to zero) is the
        integrator, a negative delay is none."""
        return cls(k=k, alpha=alpha if alpha > 1.0 / MAGNITUDE else 0.0, theta=max(theta, 0.0))

    # -- derived quantities -------------------------------------------------------------
    @property
    def static_gain(self) -> float:
        """K = k/α (infinite for an integrator)."""
        return self.k / self.alpha if self.alpha > 0 else math.copysign(math.inf, self.k)

    @property
    def time_constant(self) -> float:
        """τ = 1/α (infinite for an integrator)."""
        return 1.0 / self.alpha if self.alpha > 0 else math.inf

    def freqresp(self, omega: np.ndarray | float) -> np.ndarray:
        """Frequency response ``g(jω)`` at angular frequencies ``omega`` (rad per time unit)."""
        w = np.asarray(omega, dtype=float)
        return self.k * np.exp(-1j * w * self.theta) / (1j * w + self.alpha)

    def step(self, t: np.ndarray | float) -> np.ndarray:
        """Closed-form unit-step response at times ``t`` (time unit)."""
        tt = np.asarray(t, dtype=float) - self.theta
        tt = np.where(tt > 0, tt, 0.0)
        if self.alpha == 0.0:
            return self.k * tt
        # k (1 - e^{-α t}) / α, written with expm1 so tiny α keeps full precision
        return -self.k * np.expm1(-self.alpha * tt) / self.alpha

    def scaled(
        self, gain: float = 1.0, pole: float = 1.0, delay: float = 1.0, delay_shift: float = 0.0
    ) -> Element:
        """The element with k·gain, α·pole and θ·delay + delay_shift (a mismatched plant)."""
        return Element(
            k=self.k * gain, alpha=self.alpha * pole, theta=self.theta * delay + delay_shift
        )

    def discretize(self, ts: float) -> DiscreteElement:
        """Exact zero-order-hold discretisation with sample time ``ts`` (time unit).

        The dead time θ = (d + f)·ts with whole part d and fraction 0 ≤ f < 1. Over one
        sample the held input u_{n-d} acts for the last (1 − f)·ts and u_{n-d-1} for the
        first f·ts, so

            x_{n+1} = a x_n + b0 u_{n-d} + b1 u_{n-d-1},   y_n = x_n,

        with a = e^{-α ts}, b0 = k(1 − e^{-α(1−f)ts})/α, b1 = k(e^{-α(1−f)ts} − e^{-α ts})/α
        (k(1−f)ts and k f ts when α = 0). Sampled output equals the continuous one exactly.
        """
        ts = _finite("ts", ts)
        if ts <= 0:
            raise ModelError(f"sample time ts={ts!r} must be > 0")
        ratio = self.theta / ts
        if ratio > MAX_DELAY_SAMPLES:
            raise ModelError(
                f"theta={self.theta:g} is {ratio:,.0f} samples of {ts:g}; at most "
                f"{MAX_DELAY_SAMPLES:,} samples of dead time are supported"
            )
        d = math.floor(ratio)
        f = ratio - d
        if f > 1.0 - _FRACTION_SNAP:
            d, f = d + 1, 0.0
        elif f < _FRACTION_SNAP:
            f = 0.0
        a = math.exp(-self.alpha * ts)
        if self.alpha == 0.0:
            b0 = self.k * (1.0 - f) * ts
            b1 = self.k * f * ts
        else:
            # -expm1(-x) = 1 - e^{-x}, exact for small x
            late = -math.expm1(-self.alpha * (1.0 - f) * ts)
            full = -math.expm1(-self.alpha * ts)
            b0 = self.k * late / self.alpha
            b1 = self.k * (full - late) / self.alpha
        return DiscreteElement(a=a, b0=b0, b1=b1, d=d, ts=ts)


@dataclass(frozen=True)
class DiscreteElement:
    """``x_{n+1} = a x_n + b0 u_{n-d} + b1 u_{n-d-1}``, ``y_n = x_n`` (`Element.discretize`)."""

    a: float
    b0: float
    b1: float
    d: int
    ts: float

    @property
    def taps(self) -> int:
        """Number of past inputs the element reads: d + 1 when the delay has a fraction."""
        return self.d + (1 if self.b1 != 0.0 else 0)

    def freqresp(self, omega: np.ndarray | float) -> np.ndarray:
        """Discrete frequency response at ``z = e^{jω ts}``."""
        z = np.exp(1j * np.asarray(omega, dtype=float) * self.ts)
        return (self.b0 + self.b1 / z) * z ** (-float(self.d)) / (z - self.a)

    def filter(self, u: np.ndarray) -> np.ndarray:
        """Output for an input sequence ``u`` from rest: the exact discrete filter
        ``z^{-d-1}(b0 + b1 z^{-1}) / (1 − a z^{-1})`` (vectorised; equals `simulate`)."""
        from scipy import signal  # imported here: it is slow to import

        u = np.asarray(u, dtype=float)
        x = signal.lfilter([self.b0, self.b1], [1.0, -self.a], u)
        out = np.empty_like(x)
        shift = min(self.d + 1, x.size)  # y_n = x_n: one sample of transport through the state
        out[:shift] = 0.0
        out[shift:] = x[: x.size - shift]
        return out

    def simulate(self, u: np.ndarray) -> np.ndarray:
        """Output for an input sequence ``u`` from rest (reference loop, used in tests)."""
        u = np.asarray(u, dtype=float)
        y = np.zeros_like(u)
        x = 0.0
        for n in range(u.size):
            y[n] = x
            u0 = u[n - self.d] if n - self.d >= 0 else 0.0
            u1 = u[n - self.d - 1] if n - self.d - 1 >= 0 else 0.0
            x = self.a * x + self.b0 * u0 + self.b1 * u1
        return y
