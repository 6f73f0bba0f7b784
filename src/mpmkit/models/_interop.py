"""python-control interop (``pip install mpmkit[interop]``): models to and from ``control``.

Delays are carried exactly, never approximated (no Padé):

- discrete time (``ts`` given, or a `ProcessModel`'s ``sample_time``): each element is its
  exact zero-order-hold discretisation ``(b0 z + b1) / (z^{d+1} (z − a))`` — the delay is
  the factor z^{-d} and a fractional delay the ``b1`` term (`Element.discretize`);
  `to_control_ss` gives the whole matrix's discrete realisation instead;
- continuous time (``ts=None`` with a `TransferMatrix`, or ``continuous=True``): each
  element is ``k / (s + α)`` and the delays θ_ij travel beside it as the attribute
  ``delays`` (an n_out × n_in array, time unit) of the returned transfer function. Arithmetic
  on it in python-control drops the attribute, as python-control has no delays.

`from_control` inverts both, and refuses elements that are not first order (such as a
Padé-approximated delay) rather than guessing.
"""

from __future__ import annotations

import math

import numpy as np

from mpmkit.errors import ModelError
from mpmkit.models._element import Element
from mpmkit.models._matrix import TransferMatrix
from mpmkit.models._process import ProcessModel

__all__ = ["from_control", "to_control", "to_control_ss"]

_RTOL = 1e-9


def _control():
    try:
        import control
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError(
            "python-control is not installed: pip install 'mpmkit[interop]'"
        ) from None
    return control


def _matrix_and_names(obj: ProcessModel | TransferMatrix):
    if isinstance(obj, ProcessModel):
        return obj.G, {"inputs": obj.input_names, "outputs": obj.output_names}
    return obj, {}


def to_control(
    obj: ProcessModel | TransferMatrix, ts: float | None = None, continuous: bool = False
):
    """A python-control ``TransferFunction`` of ``obj`` (see the module notes on delays).

    A `ProcessModel` is discretised at its ``sample_time`` (unless ``continuous``) and names
    the inputs and outputs; a `TransferMatrix` is continuous unless ``ts`` is given.

    Returns
    -------
    control.TransferFunction
        Discrete (at the model's sample time, delays as exact ``z^-(d+1)`` factors) or
        continuous (delays in its ``delays`` attribute).

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> sysd = to_control(wood_berry())
    >>> sysd.noutputs, sysd.ninputs, sysd.dt
    (2, 2, 1.0)
    """
    control = _control()
    G, names = _matrix_and_names(obj)
    if isinstance(obj, ProcessModel) and ts is None and not continuous:
        ts = obj.sample_time
    n_out, n_in = G.shape
    num = [[np.array([0.0]) for _ in range(n_in)] for _ in range(n_out)]
    den = [[np.array([1.0]) for _ in range(n_in)] for _ in range(n_out)]
    delays = np.zeros((n_out, n_in))
    for i, j, e in G:
        if e is None:
            continue
        if len(e.parts) > 1:
            raise ModelError(
                f"element ({i}, {j}) is a sum of {len(e.parts)} parts: python-control's "
                "transfer functions hold one delay per channel, and the parts' delays differ; "
                "export its parts as separate models"
            )
        if continuous or ts is None:
            num[i][j], den[i][j] = np.array([e.k]), np.array([1.0, e.alpha])
            delays[i, j] = e.theta
        else:
            d = e.discretize(ts)
            num[i][j] = np.array([d.b0, d.b1])
            den[i][j] = np.concatenate([[1.0, -d.a], np.zeros(d.d + 1)])
    dt = 0 if continuous or ts is None else float(ts)
    sys = control.tf(num, den, dt, **names)
    if dt == 0:
        sys.delays = delays
    return sys


def to_control_ss(model: ProcessModel):
    """The model's discrete realisation (`TransferMatrix.realize`) as a python-control
    ``StateSpace``: delays are states of the delay lines, exact.

    Returns
    -------
    control.StateSpace
        The discrete state-space model at the model's sample time.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> to_control_ss(wood_berry()).nstates
    14
    """
    control = _control()
    ss = model.G.realize(model.sample_time)
    D = np.zeros((ss.C.shape[0], ss.B.shape[1]))
    return control.ss(
        ss.A,
        ss.B,
        ss.C,
        D,
        model.sample_time,
        inputs=model.input_names,
        outputs=model.output_names,
    )


def _poly(p) -> np.ndarray:
    p = np.atleast_1d(np.asarray(p, dtype=float))
    nz = np.flatnonzero(p)
    return p[nz[0] :] if nz.size else np.zeros(1)


def _discrete_element(num: np.ndarray, den: np.ndarray, ts: float, where: str) -> Element:
    """Invert `Element.discretize`: ``(b0 z + b1) / (z^{d+1}(z − a))`` → k, α, θ."""
    num, den = num / den[0], den / den[0]
    tail = den[2:]
    if den.size < 3 or np.any(np.abs(tail) > _RTOL * np.abs(den[:2]).max()):
        raise ModelError(f"{where}: denominator is not z^(d+1)(z - a): {den.tolist()}")
    if num.size > 2:
        raise ModelError(f"{where}: numerator is not b0 z + b1: {num.tolist()}")
    b0, b1 = (num[0], num[1]) if num.size == 2 else (0.0, num[0])
    a, d = -den[1], den.size - 3
    if b0 == 0.0:  # the whole sample is delayed: (b1)/(z^{d+1}(z-a)) = b1 z/(z^{d+2}(z-a))
        b0, b1, d = b1, 0.0, d + 1
    if not 0.0 < a <= 1.0:
        raise ModelError(f"{where}: pole a={a!r} is not that of a stable first-order element")
    b0, b1, a = float(b0), float(b1), float(a)
    alpha = -math.log(a) / ts
    if alpha == 0.0:
        k = (b0 + b1) / ts
        f = b1 / (k * ts)
    else:
        full = -math.expm1(-alpha * ts)
        k = alpha * (b0 + b1) / full
        late = b0 * alpha / k
        f = 1.0 + math.log1p(-late) / (alpha * ts)
    f = 0.0 if b1 == 0.0 else min(max(f, 0.0), 1.0)  # rounding only moves f by ~1e-16
    return Element(k, alpha, (d + f) * ts)


def _continuous_element(num: np.ndarray, den: np.ndarray, theta: float, where: str) -> Element:
    num, den = num / den[0], den / den[0]
    if den.size != 2 or num.size != 1:
        raise ModelError(
            f"{where}: not a first-order element k/(s + alpha) (num {num.tolist()}, den "
            f"{den.tolist()}); give delays as delays=, not as a Padé approximation"
        )
    return Element(float(num[0]), float(den[1]), float(theta))


def from_control(sys, delays: np.ndarray | None = None) -> TransferMatrix:
    """A `TransferMatrix` from a python-control transfer function made by `to_control` (or
    of that form): first-order elements, delays exact.

    For a continuous ``sys`` the delays come from ``delays`` (n_out × n_in, time unit), else
    from its ``delays`` attribute, else zero; a discrete ``sys`` carries them itself.

    Returns
    -------
    TransferMatrix
        One first-order `Element` per non-zero entry of ``sys``.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> G = from_control(to_control(wood_berry().G))
    >>> G.shape, round(G[0, 0].static_gain, 6)
    ((2, 2), 12.8)
    """
    control = _control()
    if not isinstance(sys, control.TransferFunction):
        sys = control.tf(sys)
    n_out, n_in = sys.noutputs, sys.ninputs
    dt = sys.dt
    discrete = bool(dt) and dt is not True
    if dt is True:
        raise ModelError("a discrete system needs a numeric sample time (dt=True has none)")
    if not discrete:
        delays = getattr(sys, "delays", None) if delays is None else delays
        delays = np.zeros((n_out, n_in)) if delays is None else np.asarray(delays, float)
        if delays.shape != (n_out, n_in):
            raise ModelError(f"delays have shape {delays.shape}; expected {(n_out, n_in)}")
    rows: list[list[Element | None]] = [[None] * n_in for _ in range(n_out)]
    for i in range(n_out):
        for j in range(n_in):
            num, den = _poly(sys.num[i][j]), _poly(sys.den[i][j])
            if not np.any(num):
                continue
            where = f"element ({i}, {j})"
            rows[i][j] = (
                _discrete_element(num, den, float(dt), where)
                if discrete
                else _continuous_element(num, den, delays[i, j], where)
            )
    return TransferMatrix(rows)
