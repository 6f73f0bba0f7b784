"""The row model of the time-domain fit: the signals of one CV row, each channel's exact
ZOH response, the parameter bounds and the Jacobian.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

import mpmkit.detection.timedomain._linalg as _linalg
from mpmkit.detection.timedomain._linalg import lstsq
from mpmkit.limits import MAX_DELAY_SAMPLES
from mpmkit.models import Element

__all__ = ["RowData", "RowModel", "delay_grid_size", "mode_response", "response"]


@dataclass(frozen=True)
class RowData:
    """The signals of one CV row, per gap-free segment, in deviation variables.

    ``u``: list of (n_s, n_in) MV arrays; ``y``: list of (n_s,) CV arrays; the first
    ``skip`` samples of each segment are left out of the cost (the model's warm-up).
    ``away``: per segment, whether it may start away from rest (a historian export, a
    segment after a gap): its channels' free responses from an unknown initial state,
    x₀ e^{−α_p t} at each part's plant pole, are fitted with it (`RowModel.free_spec`).
    ``empty``: the MVs (columns of ``u``) the model gives the row no channel from, that
    move: whether the CV responds to them is tested (`omitted_test`).

    Examples
    --------
    >>> import numpy as np
    >>> u = np.zeros((100, 2))
    >>> data = RowData([u], [np.zeros(100)], skip=5)
    >>> data.skip, data.away
    (5, ())
    """

    u: list[np.ndarray]
    y: list[np.ndarray]
    skip: int
    away: tuple[bool, ...] = ()
    empty: tuple[int, ...] = ()


def response(
    e: Element,
    rho: float,
    alpha: float | None,
    dtheta: float,
    ts: float,
    u: np.ndarray,
    integrating: bool | None = None,
) -> np.ndarray:
    """Output of the plant channel (ρ, α_p, Δθ) against model channel ``e`` for a held
    input ``u`` from rest (exact ZOH; `Element.mismatched`: a sum of elements keeps its
    shape, and an integrating one moves only its reference's pole).

    Returns
    -------
    (n,) array
        The channel's output.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e = Element.fotd(gain=2.0, time_constant=8.0, delay=3.0)
    >>> y = response(e, 1.0, None, 0.0, 1.0, np.ones(200))
    >>> round(float(y[-1]), 4), float(y[2])
    (2.0, 0.0)
    """
    return e.mismatched(rho, alpha, dtheta, integrating).discretize(ts).filter(u)


def mode_response(k: float, alpha: float, theta: float, ts: float, u: np.ndarray) -> np.ndarray:
    """Output of one first-order mode k e^{−θs}/(s+α) for a held input ``u`` from rest.

    Returns
    -------
    (n,) array
        The mode's output.

    Examples
    --------
    >>> import numpy as np
    >>> y = mode_response(1.0, 0.5, 0.0, 1.0, np.ones(100))
    >>> round(float(y[-1]), 6)
    2.0
    """
    return Element.fitted(k, alpha, theta).discretize(ts).filter(u)


#: Memory the cached channel responses of one row model may take (a year of 10-s samples
#: is 25 MB per response).
CACHE_BYTES = 64 * 2**20


class RowModel:
    """Prediction of one row for given channel parameters, prefiltered by A(q).

    Parameters are held as, per channel c, (ρ_c, s_c, Δθ_c) with s_c = log α_p for a
    channel whose model has a pole and s_c = α_p for an integrating one (bounded at 0).

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> e = Element.fotd(gain=2.0, time_constant=8.0, delay=3.0)
    >>> u = np.random.default_rng(0).standard_normal((200, 1))
    >>> data = RowData([u], [response(e, 1.0, None, 0.0, 1.0, u[:, 0])], 0)
    >>> model = RowModel([e], [0], data, 1.0, [False])
    >>> model.cols, model.target.size
    ([0], 200)
    """

    def __init__(
        self,
        elements: list[Element],
        cols: list[int],
        data: RowData,
        ts: float,
        integrating: list[bool],
        ar: np.ndarray | None = None,
    ) -> None:
        self.el, self.cols, self.data, self.ts = elements, cols, data, ts
        self.integrating = integrating
        self._cache: dict[tuple[int, float, float], np.ndarray] = {}
        self._pole_cache: dict[tuple[float, int, int], np.ndarray] = {}
        self.ar = np.array([1.0]) if ar is None else np.asarray(ar, dtype=float)
        p = self.ar.size - 1
        self.keep = [np.arange(len(y)) >= data.skip + p for y in data.y]
        self.target = self._filter(data.y)
        #: the segment of each constant: one per segment, none when A(q) differences
        #: (A(1) = 0)
        differences = abs(float(np.sum(self.ar))) <= 1e-9
        self.const_segments = [] if differences else list(range(len(data.y)))
        cst = [self._only(s, np.ones(len(data.y[s]))) for s in self.const_segments]
        self.free_spec = self._free_spec(data, ts, p)
        self._free_cache: dict[tuple, np.ndarray] = {}
        self.constants = np.column_stack(cst) if cst else np.zeros((self.target.size, 0))

    def _only(self, s: int, x: np.ndarray) -> np.ndarray:
        """A(q)·x in segment ``s`` and zero in the others, warm-ups cut off."""
        return self._filter([x if k == s else np.zeros(len(y)) for k, y in enumerate(self.data.y)])

    def _free_spec(self, data: RowData, ts: float, p: int) -> list[tuple[int, int, int]]:
        """(segment, channel, part) of each free response fitted: in every segment that
        may start away from rest (`RowData.away`), each channel part's response from an
        unknown initial state, x₀ e^{−α_p t} at the part's plant pole (an integrating
        channel's reference not: its free response is the segment's constant). A part
        the warm-up has already let decay at the model's pole (e^{−α T_w} < 1e-3) is left
        out."""
        gone = data.skip + p
        out = []
        for s, away in enumerate(data.away):
            for c, e in enumerate(self.el if away else []):
                ref = getattr(e, "reference", 0) if self.integrating[c] else -1
                for r, q in enumerate(e.parts):
                    if r != ref and q.alpha * ts * gone < 7.0 and q.alpha > 0:
                        out.append((s, c, r))
        return out

    def free_pole(self, c: int, r: int, s_c: float) -> float:
        """Part ``r`` of channel ``c``'s plant pole at the channel's fit parameter ``s_c``."""
        a = self.alpha_of(c, s_c)
        e = self.el[c]
        if len(e.parts) == 1:
            return a
        return e.mismatched(1.0, a, 0.0, integrating=self.integrating[c]).parts[r].alpha

    def free_column(self, k: int, s_c: float, raw: bool = False) -> np.ndarray:
        """Free response ``k`` of `free_spec` at the channel's ``s_c``: A(q)·e^{−α t} in its
        segment (``raw``: unfiltered, that segment only)."""
        seg, c, r = self.free_spec[k]
        a = self.free_pole(c, r, s_c)
        x = np.exp(-a * self.ts * np.arange(len(self.data.y[seg])))
        if raw:
            return x
        key = (k, float(s_c))
        hit = self._free_cache.get(key)
        if hit is None:
            if len(self._free_cache) > 4 * max(len(self.free_spec), 1):
                self._free_cache.clear()
            hit = self._free_cache[key] = self._only(seg, x)
        return hit

    def nuisance(self, s_values) -> np.ndarray:
        """The linear nuisance columns at the channels' fit parameters ``s_values``: the
        segments' constants, then the free responses (`free_spec`)."""
        free = [self.free_column(k, s_values[c]) for k, (_, c, _) in enumerate(self.free_spec)]
        if not free:
            return self.constants
        return np.column_stack([self.constants, *free])

    def _prefilter(self, x: np.ndarray) -> np.ndarray:
        """A(q) x from rest (x itself for white noise, A = 1: no copy)."""
        if self.ar.size == 1 and self.ar[0] == 1.0:
            return x
        # the FIR filter A(q) along the last axis, as lfilter(ar, [1], x) computes it,
        # without importing scipy.signal (a second of start-up) for it
        out = self.ar[0] * x
        for k in range(1, min(self.ar.size, x.shape[-1])):
            out[..., k:] += self.ar[k] * x[..., :-k]
        return out

    def _filter(self, series: list[np.ndarray]) -> np.ndarray:
        out = [self._prefilter(s)[m] for s, m in zip(series, self.keep, strict=True)]
        return np.concatenate(out) if out else np.zeros(0)

    def alpha_of(self, c: int, s: float) -> float:
        # a Gauss–Newton step of the profile may leave the fit's bounds: keep exp finite
        return max(s, 0.0) if self.integrating[c] else math.exp(min(max(s, -700.0), 700.0))

    def basis(self, c: int, s: float, dtheta: float) -> np.ndarray:
        """A(q)·φ_c: the prefiltered response of the channel with ρ = 1 (cached)."""
        key = (c, float(s), float(dtheta))
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        a = self.alpha_of(c, s)
        out = self._filter([self._response(c, a, dtheta, k) for k in range(len(self.data.u))])
        # a few responses per channel, and at most `CACHE_BYTES` of them on long records
        # (but always the current one of every channel and two more)
        room = max(len(self.cols) + 2, CACHE_BYTES // max(out.nbytes, 1))
        while len(self._cache) >= min(8 * len(self.cols), room):
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = out
        return out

    def raw_basis(self, c: int, s: float, dtheta: float) -> list[np.ndarray]:
        """Per segment, A(q)·φ_c before the warm-up is cut off (the start of `shifted`)."""
        a = self.alpha_of(c, s)
        return [self._prefilter(self._response(c, a, dtheta, k)) for k in range(len(self.data.u))]

    def _response(self, c: int, alpha: float, dtheta: float, k: int) -> np.ndarray:
        """`response` of channel ``c`` with ρ = 1 in segment ``k``, each input filtered by a
        pole once (`DiscreteElement.pole_filter`, cached): the fit tries many delays and
        delay fractions at one pole."""
        j = self.cols[c]
        disc = self.el[c].mismatched(1.0, alpha, dtheta, self.integrating[c]).discretize(self.ts)
        u = self.data.u[k][:, j]
        out = None
        for p in disc.parts:
            key = (float(p.a), k, j)
            x = self._pole_cache.get(key)
            if x is None:
                # as the responses' cache: `CACHE_BYTES`, but always one per channel
                room = max(len(self.cols), CACHE_BYTES // max(u.nbytes, 1))
                if len(self._pole_cache) >= room:
                    self._pole_cache.pop(next(iter(self._pole_cache)))
                x = self._pole_cache[key] = p.pole_filter(u)
            y = p.from_pole(x)
            out = y if out is None else out + y
        return out

    def shifted(self, raw: list[np.ndarray], k: int) -> np.ndarray:
        """`basis` with k more whole samples of delay, from its `raw_basis`.

        Exact: the element and A(q) are both linear, time-invariant and start from rest in
        every segment, so k more samples of dead time shift the prefiltered response by k
        samples (zeros in front); one shift replaces two filters over the record."""
        out = []
        for x, m in zip(raw, self.keep, strict=True):
            y = np.empty_like(x)
            y[: min(k, x.size)] = 0.0
            if k < x.size:
                y[k:] = x[: x.size - k]
            out.append(y[m])
        return np.concatenate(out) if out else np.zeros(0)

    def lagged(
        self, raws: list[list[np.ndarray]], mats: list[np.ndarray], n_shifts: int
    ) -> tuple[list[np.ndarray], np.ndarray]:
        """Inner products of every whole-sample shift of the ``raws`` in one pass over the data.

        With x_r,k = ``shifted(raws[r], k)`` for k = 0 … ``n_shifts`` − 1, returns
        ``C[m][:, r, k] = mats[m]ᵀ x_r,k`` (a 1-D ``mats[m]`` gives one row) and
        ``S[r, q, k] = x_r,kᵀ x_q,k``. Each block of rows of ``mats`` is read once for all
        shifts (a matrix product with the block's lag matrix, a strided view of the raw
        response), instead of once per shift: a delay scan over a year of data reads the
        Jacobian once instead of 50 times, and no shifted copy of a response is formed.
        S comes from the unshifted products less the few terms a shift moves past either
        end of the kept span.
        """
        K, R = n_shifts, len(raws)
        C = [np.zeros((1 if m.ndim == 1 else m.shape[1], R, K)) for m in mats]
        S = np.zeros((R, R, K))
        ks = np.arange(K)
        off = 0
        for seg, keep in enumerate(self.keep):
            L = keep.size
            st = L - int(np.count_nonzero(keep))  # the kept samples are a tail
            if st >= L:
                continue
            views = [
                sliding_window_view(np.concatenate([np.zeros(K - 1), raw[seg]]), K) for raw in raws
            ]
            for a in range(st, L, _linalg.LAG_BLOCK):
                b = min(a + _linalg.LAG_BLOCK, L)
                # column k of a block: the response shifted by k samples, raw[n − k]
                blocks = [np.ascontiguousarray(v[a:b, ::-1]) for v in views]
                for M, out in zip(mats, C, strict=True):
                    rows = M[off + a - st : off + b - st]
                    for r, B in enumerate(blocks):
                        out[:, r, :] += rows.T @ B if rows.ndim == 2 else rows @ B
            for r, q in itertools.product(range(R), repeat=2):
                if q < r:
                    S[r, q] = S[q, r]
                    continue
                prod = raws[r][seg] * raws[q][seg]
                head = np.concatenate([[0.0], np.cumsum(prod[:st])])  # Σ over [0, h)
                tail = np.concatenate([[0.0], np.cumsum(prod[::-1][: min(K, L)])])
                # shift k keeps raw[i] for i in [st − k, L − k)
                S[r, q] += (
                    float(np.dot(raws[r][seg], raws[q][seg]))
                    - head[np.maximum(st - ks, 0)]
                    - tail[np.minimum(ks, L)]
                )
            off += L - st
        return C, S

    def drop_cache(self) -> None:
        """Forget the cached responses (a candidate no longer in use)."""
        self._cache.clear()

    def design(self, eta: np.ndarray) -> np.ndarray:
        """Columns [A φ_c …, A·1_segment …] for nonlinear parameters η = (s_c, Δθ_c)…"""
        phis = [self.basis(c, eta[2 * c], eta[2 * c + 1]) for c in range(len(self.cols))]
        return np.column_stack([*phis, self.nuisance(eta[0::2])])

    def project(self, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Linear parameters (ρ…, c…) by least squares and the residual (variable projection)."""
        X = self.design(eta)
        beta = lstsq(X, self.target)
        return beta, self.target - X @ beta

    def residual_full(self, theta: np.ndarray) -> np.ndarray:
        """Residual for the full vector (ρ_c, s_c, Δθ_c for each c, then constants)."""
        nc = len(self.cols)
        pred = np.zeros_like(self.target)
        for c in range(nc):
            rho, s, dth = theta[3 * c : 3 * c + 3]
            pred += rho * self.basis(c, s, dth)
        pred += self.nuisance(theta[1 : 3 * nc : 3]) @ theta[3 * nc :]
        return self.target - pred


def _bounds(model: RowModel) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = [], []
    for c, e in enumerate(model.el):
        if model.integrating[c]:
            lo.append(0.0)
            hi.append(np.inf)
        else:
            lo.append(math.log(e.alpha) - 6.0)  # τ within e^{±6} of the model's
            hi.append(math.log(e.alpha) + 6.0)
        lo.append(-e.theta)
        hi.append(_longest(e, model.ts, 40))
    return np.array(lo), np.array(hi)


def _full_bounds(model: RowModel, size: int) -> tuple[np.ndarray, np.ndarray]:
    """`_bounds` of η placed in the full vector (ρ_c, s_c, Δθ_c …, constants) of ``size``:
    the poles and delays bounded, gains and constants free."""
    lo, hi = np.full(size, -np.inf), np.full(size, np.inf)
    pole_delay = np.ravel([[3 * m + 1, 3 * m + 2] for m in range(len(model.cols))])
    lo[pole_delay], hi[pole_delay] = _bounds(model)
    return lo, hi


def _longest(e: Element, ts: float, more: int) -> float:
    """The largest Δθ searched: θ + ``more`` samples (a plant delay up to 2θ + ``more``
    samples), within the dead time the package supports (`MAX_DELAY_SAMPLES`)."""
    return min(e.theta + more * ts, MAX_DELAY_SAMPLES * ts - max(p.theta for p in e.parts))


def delay_grid_size(e: Element, ts: float) -> int:
    """How many whole-sample delays the fit scans for a channel of element ``e``.

    Returns
    -------
    int
        The number of whole-sample delays.

    Examples
    --------
    >>> from mpmkit.models import Element
    >>> delay_grid_size(Element.fotd(gain=2.0, time_constant=8.0, delay=3.0), 1.0)
    28
    """
    return int(_whole_samples(-e.theta, _longest(e, ts, 20), ts).size)


def _whole_samples(lo: float, hi: float, ts: float) -> np.ndarray:
    return np.concatenate([[lo], np.arange(math.ceil(lo / ts), math.floor(hi / ts) + 1) * ts])


def _jacobian(model: RowModel, theta: np.ndarray) -> np.ndarray:
    """∂r/∂θ of the full parameter vector: analytic for ρ and constants, differences else."""
    nc = len(model.cols)
    # column-major: each column is written, and the fit reads it, as one contiguous run
    J = np.zeros((model.target.size, theta.size), order="F")
    for c in range(nc):
        _channel_jacobian(model, theta, c, J)
    J[:, 3 * nc :] = -model.nuisance(theta[1 : 3 * nc : 3])
    return J


def _channel_jacobian(model: RowModel, theta: np.ndarray, c: int, J: np.ndarray) -> None:
    """Write channel ``c``'s three columns (ρ, s, Δθ) of `_jacobian` into ``J``."""
    rho, s, dth = theta[3 * c : 3 * c + 3]
    J[:, 3 * c] = -model.basis(c, s, dth)
    hs = 1e-4 * max(abs(s), 1.0) if not model.integrating[c] else 1e-4 * max(s, 1e-3)
    if model.integrating[c]:
        # one-sided at the bound α_p = 0
        J[:, 3 * c + 1] = -rho * (model.basis(c, s + hs, dth) - model.basis(c, s, dth)) / hs
    else:
        up, dn = model.basis(c, s + hs, dth), model.basis(c, s - hs, dth)
        J[:, 3 * c + 1] = -rho * (up - dn) / (2 * hs)
    hd = 1e-3 * model.ts
    up, dn = model.basis(c, s, dth + hd), model.basis(c, s, dth - hd)
    J[:, 3 * c + 2] = -rho * (up - dn) / (2 * hd)
    # the channel's free responses move with its pole too
    first = 3 * len(model.cols) + model.constants.shape[1]
    for k, (_, ck, _) in enumerate(model.free_spec):
        if ck == c and k + first < theta.size:
            x0 = theta[first + k]
            d = (model.free_column(k, s + hs) - model.free_column(k, s)) / hs
            J[:, 3 * c + 1] -= x0 * d


def _log_to_pole(blk: np.ndarray, alpha: float) -> np.ndarray:
    """D blk D with D = diag(1, α, 1): a (ρ, log α_p, Δθ) covariance in (ρ, α_p, Δθ),
    entry by entry (an infinite variance of an unidentifiable parameter stays infinite
    where a matrix product would spread 0·∞ = NaN over the block)."""
    d = np.array([1.0, alpha, 1.0])
    with np.errstate(invalid="ignore"):
        return blk * np.outer(d, d)


def _example_row() -> tuple[RowModel, np.ndarray]:
    """A one-channel row model of 400 noisy samples and its true parameters, for examples."""
    e = Element.fotd(gain=2.0, time_constant=8.0, delay=3.0)
    rng = np.random.default_rng(0)
    u = rng.standard_normal((400, 1))
    y = response(e, 1.0, None, 0.0, 1.0, u[:, 0]) + 0.1 * rng.standard_normal(400)
    model = RowModel([e], [0], RowData([u], [y], 0), 1.0, [False])
    return model, np.array([1.0, math.log(e.alpha), 0.0, 0.0])
