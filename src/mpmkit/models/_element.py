"""First-order transfer-function elements with dead time, and their exact ZOH discretisation.

Every element is held in the paper's form (eq. 2b)

    g(s) = k e^{-θ s} / (s + α),      α ≥ 0,

which covers the three forms the project needs: the paper's k/(s+α) (including the
near-integrators α = 1e-6 of eq. 2c), the first-order-plus-dead-time K/(τs+1)
(k = K/τ, α = 1/τ) and the pure integrator k/s (α = 0).

A channel that one such element cannot hold (an inverse response, a lead, an integrator
with a lag beside it) is a `SumElement`, a sum of them, Σ_r k_r e^{-θ_r s}/(s + α_r).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpmkit.errors import ModelError
from mpmkit.limits import MAGNITUDE, MAX_DELAY_SAMPLES, count_text

__all__ = ["DiscreteElement", "DiscreteSum", "Element", "SumElement"]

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


def _pole_filter(a: float, u: np.ndarray) -> np.ndarray:
    """x_n = a·x_{n−1} + u_n from rest (what ``lfilter([1], [1, −a], u)`` computes), as
    the unit lower-bidiagonal solve (I − a·q⁻¹) x = u by LAPACK's banded triangular solver:
    forward substitution, the same recursion, without importing scipy.signal for it (half
    a second of start-up)."""
    from scipy.linalg import lapack

    u = np.array(u, dtype=float)  # a copy: the solver overwrites it
    if a == 0.0 or u.size < 2:
        return u
    ab = np.empty((2, u.size))
    ab[0] = 1.0  # the unit diagonal (not read: diag="U")
    ab[1] = -a  # the sub-diagonal; its last entry lies outside the matrix and is not read
    x, info = lapack.dtbtrs(ab, u[:, None], uplo="L", diag="U", overwrite_b=1)
    if info != 0:  # only a malformed argument can fail: the diagonal is unit
        raise ModelError(f"first-order filter: LAPACK dtbtrs returned info={info}")
    return x[:, 0]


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

    Examples
    --------
    >>> e = Element(k=2.0, alpha=0.5, theta=1.0)  # 4 e^{-s} / (2 s + 1)
    >>> e.static_gain, e.time_constant
    (4.0, 2.0)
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
        integrator, a negative (or below 1e-100) delay is none."""
        small = 1.0 / MAGNITUDE
        return cls(
            k=k, alpha=alpha if alpha > small else 0.0, theta=theta if theta > small else 0.0
        )

    def mismatched(
        self,
        rho: float = 1.0,
        alpha: float | None = None,
        dtheta: float = 0.0,
        integrating: bool | None = None,
    ) -> Element:
        """The plant channel of the ratio parameters of paper eq. 11 against this model
        channel: k·ρ, the pole α (default the model's) and θ + Δθ, read as `fitted`
        reads fitted numbers. Π = g_p/g_m = ρ (jω + α_m)/(jω + α) e^{−jωΔθ}.
        ``integrating`` (how the diagnosis reads the channel) matters only for a sum."""
        return Element.fitted(
            rho * self.k, self.alpha if alpha is None else alpha, self.theta + dtheta
        )

    # -- derived quantities -------------------------------------------------------------
    @property
    def parts(self) -> tuple[Element, ...]:
        """The first-order parts whose sum the channel is: the element itself."""
        return (self,)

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
                f"theta={self.theta:g} is {count_text(ratio)} samples of {ts:g}; at most "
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
    """``x_{n+1} = a x_n + b0 u_{n-d} + b1 u_{n-d-1}``, ``y_n = x_n`` (`Element.discretize`).

    Examples
    --------
    >>> d = Element(k=2.0, alpha=0.5, theta=1.0).discretize(0.1)
    >>> d.d, round(d.a, 6)
    (10, 0.951229)
    """

    a: float
    b0: float
    b1: float
    d: int
    ts: float

    @property
    def parts(self) -> tuple[DiscreteElement, ...]:
        """The first-order parts whose sum the element is: itself (see `DiscreteSum`)."""
        return (self,)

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
        u = np.asarray(u, dtype=float)
        if u.ndim != 1:
            raise ValueError(f"filter takes one input sequence, got an array of shape {u.shape}")
        return self.from_pole(self.pole_filter(u))

    def pole_filter(self, u: np.ndarray) -> np.ndarray:
        """The pole's part alone, ``u / (1 − a z^{-1})`` from rest: what `from_pole` turns
        into the output. It depends on the pole only, so a fit that tries many gains,
        delays and delay fractions at one pole filters each input once."""
        return _pole_filter(self.a, u)

    def from_pole(self, x: np.ndarray) -> np.ndarray:
        """The output from the input's `pole_filter` ``x``: ``z^{-d-1}(b0 + b1 z^{-1}) x``
        (the element is linear and time-invariant, so the order of its factors is free)."""
        v = self.b0 * x
        if self.b1 != 0.0:
            v[1:] += self.b1 * x[:-1]
        out = np.empty_like(v)
        shift = min(self.d + 1, v.size)  # y_n = x_n: one sample of transport through the state
        out[:shift] = 0.0
        out[shift:] = v[: v.size - shift]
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


class SumElement(Element):
    """A channel that is a sum of first-order parts, ``Σ_r k_r e^{-θ_r s}/(s + α_r)``.

    One part is the *reference*: by default the slowest (smallest α, an integrator if
    there is one). The element's ``k`` and ``alpha`` are the reference's and its
    ``theta`` the earliest part's delay, so every rule written for ``k e^{-θs}/(s + α)``
    reads a sum through its reference. A mismatch keeps the channel's shape
    (`mismatched`, `scaled`): every k_r times ρ, every delay plus Δθ, and every pole times
    α_p/α_ref — the plant is the model's channel on a time scale α_ref/α_p with static gain
    ρ α_ref/α_p, exactly as for one element. With an integrating reference (α_ref = 0) only
    the reference's pole moves.

    Parameters
    ----------
    parts : sequence of Element
        At least two first-order elements (not sums).
    reference : int, optional
        Index of the reference part (default: the slowest).

    Examples
    --------
    >>> s = SumElement([Element(1.0, 1.0), Element(-0.5, 4.0)])  # an inverse response
    >>> s.reference, s.static_gain
    (0, 0.875)
    """

    def __init__(self, parts, reference: int | None = None) -> None:
        parts = tuple(parts)
        if len(parts) < 2:
            raise ModelError(f"a sum of elements needs at least two parts, not {len(parts)}")
        for r, p in enumerate(parts):
            if not isinstance(p, Element) or isinstance(p, SumElement):
                raise ModelError(f"part {r + 1} is {type(p).__name__}, not a first-order Element")
        for r, p in enumerate(parts):
            for q in parts[:r]:
                if p.alpha == q.alpha and p.theta == q.theta:
                    raise ModelError(
                        f"parts {parts.index(q) + 1} and {r + 1} have the same pole "
                        f"{p.alpha:g} and delay {p.theta:g}: one element given twice? (a sum "
                        "needs parts that differ)"
                    )
        if reference is None:
            reference = min(range(len(parts)), key=lambda r: parts[r].alpha)
        if isinstance(reference, bool) or not (
            isinstance(reference, int) and 0 <= reference < len(parts)
        ):
            raise ModelError(f"reference={reference!r} is not the index of a part")
        ref = parts[reference]
        if any(p.alpha == 0 for p in parts) and ref.alpha != 0:
            raise ModelError(
                "a sum with an integrating part takes it as its reference (its mismatch "
                "ratios are the integrator's)"
            )
        if all(p.alpha > 0 for p in parts) and sum(p.k / p.alpha for p in parts) == 0:
            raise ModelError("the parts' static gains add to 0: the gain ratio is undefined")
        self._hold(parts, reference)

    def _hold(self, parts: tuple[Element, ...], reference: int) -> None:
        ref = parts[reference]
        object.__setattr__(self, "k", ref.k)
        object.__setattr__(self, "alpha", ref.alpha)
        object.__setattr__(self, "theta", min(p.theta for p in parts))
        object.__setattr__(self, "_parts", parts)
        object.__setattr__(self, "reference", reference)

    @classmethod
    def _unchecked(cls, parts: list[Element], reference: int) -> SumElement:
        """A mismatched sum, without the checks of a written one (a fitted plant may bring
        two parts' poles or delays together)."""
        out = object.__new__(cls)
        out._hold(tuple(parts), reference)
        return out

    @property
    def parts(self) -> tuple[Element, ...]:
        return self._parts

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, SumElement)
            and self.parts == other.parts
            and self.reference == other.reference
        )

    def __hash__(self) -> int:
        return hash((self.parts, self.reference))

    def __repr__(self) -> str:
        return f"SumElement({list(self.parts)!r}, reference={self.reference})"

    def mismatched(
        self,
        rho: float = 1.0,
        alpha: float | None = None,
        dtheta: float = 0.0,
        integrating: bool | None = None,
    ) -> SumElement:
        """The plant channel of (ρ, α_p, Δθ): every part's k times ρ and delay plus Δθ;
        every pole times α_p/α_ref. A channel the diagnosis reads as integrating
        (``integrating``; default: α_ref = 0) has only its reference's pole set to α_p: a
        pole below the record's resolution says nothing of the others' time scale."""
        a = self.alpha if alpha is None else alpha
        if integrating is None:
            integrating = self.alpha == 0
        out = []
        for r, p in enumerate(self.parts):
            if integrating or self.alpha == 0:
                pole = a if r == self.reference else p.alpha
            else:
                pole = p.alpha * (a / self.alpha)
            out.append(Element.fitted(rho * p.k, pole, p.theta + dtheta))
        return SumElement._unchecked(out, self.reference)

    @property
    def static_gain(self) -> float:
        """Σ_r K_r (infinite, with the integrators' sign, when a part integrates)."""
        ints = [p.k for p in self.parts if p.alpha == 0]
        if ints:
            return math.copysign(math.inf, sum(ints))
        return sum(p.k / p.alpha for p in self.parts)

    def freqresp(self, omega: np.ndarray | float) -> np.ndarray:
        return sum(p.freqresp(omega) for p in self.parts)

    def step(self, t: np.ndarray | float) -> np.ndarray:
        return sum(p.step(t) for p in self.parts)

    def scaled(
        self, gain: float = 1.0, pole: float = 1.0, delay: float = 1.0, delay_shift: float = 0.0
    ) -> SumElement:
        """Every part with k·gain, α·pole and θ·delay + delay_shift (the channel's shape
        kept; as `mismatched`, a sum with an integrator reference keeps its other poles)."""
        fixed = self.alpha == 0
        return SumElement._unchecked(
            [
                p.scaled(gain, 1.0 if fixed else pole, delay, delay_shift)
                for r, p in enumerate(self.parts)
            ],
            self.reference,
        )

    def discretize(self, ts: float) -> DiscreteSum:
        """The parts' exact ZOH discretisations (`Element.discretize`), summed."""
        return DiscreteSum(tuple(p.discretize(ts) for p in self.parts), float(ts))


@dataclass(frozen=True)
class DiscreteSum:
    """The discrete sum of a `SumElement`'s parts (each a `DiscreteElement`).

    Examples
    --------
    >>> d = SumElement([Element(1.0, 1.0), Element(-0.5, 4.0)]).discretize(0.1)
    >>> len(d.parts), d.ts
    (2, 0.1)
    """

    parts: tuple[DiscreteElement, ...]
    ts: float

    @property
    def taps(self) -> int:
        """Number of past inputs the longest part reads."""
        return max(p.taps for p in self.parts)

    def freqresp(self, omega: np.ndarray | float) -> np.ndarray:
        return sum(p.freqresp(omega) for p in self.parts)

    def filter(self, u: np.ndarray) -> np.ndarray:
        return sum(p.filter(u) for p in self.parts)
