"""Time-domain estimate of the plant-model ratio: a prediction-error fit of each CV row.

For CV row i the plant is taken to have the model's element form on every channel,

    y_i(n) − op_i = Σ_j g_ij(p_ij) u_j(n) + c_s + H_i(q) e_i(n),

g_ij = ρ_ij k_ij e^{−(θ_ij + Δθ_ij)s}/(s + α_p,ij), fitted to the **recorded** MVs (the
"direct method" of closed-loop identification). Each element is discretised exactly by
`Element.discretize` (ZOH with fractional delay), so every channel holds at least one
sample of delay and the fit is consistent in closed loop when the noise model H_i is right
(Ljung, *System Identification*, 2nd ed., §13.4). H_i = 1/A_i(q) is an autoregression
whose order an information criterion (BIC) chooses from the residuals; the fit then
minimises Σ (A_i(q) ε)² (iterated prefiltering), and a Ljung–Box test checks that what is
left is white. c_s is one constant per gap-free segment (the integrators' initial states).

The parameters map onto the ratio of paper eq. 11,

    Π_ij(ω) = g_ij / ĝ_ij = ρ (jω + α)/(jω + α_p) e^{−jωΔθ},

so the Table 2 verdicts are tests on K_p/K_m = ρ α/α_p, τ_p/τ_m = α/α_p and Δθ, the same
as for the spectral estimate. Intervals: gain and time constant from the Gauss–Newton
curvature with the residual variance, or from the profile likelihood where that curvature
says the ratio is too weakly estimated to trust it (`_profile_ratios`); delays from the
profile likelihood (never a Wald interval: the cost has kinks at whole samples and a bound
at θ_p = 0).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import linalg, optimize, signal, stats

from mpmkit.limits import MAX_DELAY_SAMPLES
from mpmkit.models import Element
from mpmkit.verdicts import INCONCLUSIVE, Tolerances, gain_verdict, time_constant_verdict

__all__ = ["RowData", "RowFit", "fit_row", "row_fisher"]

#: Largest autoregressive order of the noise model.
AR_MAX_ORDER = 10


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
    """

    u: list[np.ndarray]
    y: list[np.ndarray]
    skip: int
    away: tuple[bool, ...] = ()
    empty: tuple[int, ...] = ()


@dataclass(frozen=True)
class RowFit:
    """Fitted parameters of one row: per channel (ρ, α_p, Δθ), their covariance, noise.

    ``cov[c]`` is the 3 × 3 covariance of (ρ, α_p, Δθ) of column ``cols[c]`` from the
    Gauss–Newton curvature; ``delay_ci[c]`` the profile-likelihood interval of Δθ.
    """

    cols: tuple[int, ...]
    rho: np.ndarray
    alpha: np.ndarray
    dtheta: np.ndarray
    cov: np.ndarray
    delay_ci: tuple[tuple[float, float], ...]
    delay_ci_direction: tuple[tuple[float, float], ...]
    sigma: float
    ar: np.ndarray
    ljung_box_p: float
    n_cost: int
    noise_sensitive: str = ""
    input_correlation_p: float = math.nan
    gain_ci: tuple = ()
    dynamics_ci: tuple = ()
    form_p: float = math.nan
    break_p: float = math.nan
    #: `break_test` of the integrating channels' gains (its own, stricter level)
    break_integrating_p: float = math.nan
    #: `omitted_test`: per MV of ``RowData.empty``, p that the CV does not respond to it
    omitted_p: dict = field(default_factory=dict)
    #: (channel, "gain" | "dynamics", ratio) → `edge_cost` over σ² (None without ``tol``
    #: and on a long record); it holds the row's model: drop it once the verdicts are made
    edge: Callable[[int, str, float], float] | None = field(default=None, compare=False)


def lstsq(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least squares through the column-scaled normal equations (few columns, many rows).

    Orders of magnitude faster than an SVD for tall X; columns are scaled to unit norm so
    that the Gram matrix stays well conditioned for the solve, with an SVD fallback (on a
    long record the block QR of `qr_lstsq`: an SVD of X would copy it twice).
    """
    G, b = X.T @ X, X.T @ y
    if X.shape[0] > LONG_RECORD:
        return solve_gram(G, b, lambda: qr_lstsq(X, y))
    return solve_gram(G, b, lambda: np.linalg.lstsq(X, y, rcond=None)[0])


def qr_lstsq(X: np.ndarray, y: np.ndarray, cols: list[int] | None = None) -> np.ndarray:
    """Least squares of y on the columns ``cols`` of X (default all) through the R factor of
    [X | y], block by block (`_r_factor`): as exact as an SVD of X (the conditioning is not
    squared, as in the normal equations), without its n × p copies. The small problem
    R_11 x ≈ r_12 is solved by an SVD with the cut-off of an SVD of X (minimum norm on a
    rank-deficient X)."""
    y2 = y[:, None] if y.ndim == 1 else y
    p = X.shape[1] if cols is None else len(cols)

    def block(a: int) -> np.ndarray:
        rows = X[a : a + LAG_BLOCK] if cols is None else X[a : a + LAG_BLOCK][:, cols]
        return np.hstack([rows, y2[a : a + LAG_BLOCK]])

    R = _tsqr(block, X.shape[0], p + y2.shape[1])
    R = np.vstack([R, np.zeros((max(p - R.shape[0], 0), R.shape[1]))])
    # R has X's singular values: the cut-off numpy's least squares would take on X itself
    x = np.linalg.lstsq(R[:p, :p], R[:p, p:], rcond=np.finfo(float).eps * max(X.shape))[0]
    return x[:, 0] if y.ndim == 1 else x


def pinv_solve(G: np.ndarray, b: np.ndarray, rcond: float = 1e-12) -> np.ndarray:
    """A least-squares solution of X x ≈ y from G = XᵀX and b = Xᵀy alone: the
    pseudo-inverse of G scaled to unit diagonal (the minimum-norm solution in X's
    unit-norm column scaling), eigenvalues below ``rcond`` of the largest (singular values
    of X below 1e-6 of the largest) dropped. No n × p copy, as an SVD of X would need."""
    d = np.sqrt(np.clip(np.diag(G), 0.0, None))
    d = np.where(d > 0, d, 1.0)
    w, v = np.linalg.eigh(G / np.outer(d, d))
    ok = w > rcond * max(float(w[-1]), 0.0) if w.size else w.astype(bool)
    inv = np.where(ok, 1.0 / np.where(ok, w, 1.0), 0.0)
    scale = d if b.ndim == 1 else d[:, None]
    return (v * inv) @ (v.T @ (b / scale)) / scale


def solve_gram(G: np.ndarray, b: np.ndarray, fallback) -> np.ndarray:
    """Solve G x = b (G = XᵀX, b = Xᵀy; b may have several columns) with the columns of X
    scaled to unit norm; ``fallback()`` (an SVD least squares) when the scaled G is
    ill-conditioned. Lets a caller that holds X once solve for subsets of its columns
    without copying them."""
    d = np.sqrt(np.diag(G))
    d = np.where(d > 0, d, 1.0)
    Gs = G / np.outer(d, d)
    scale = d if b.ndim == 1 else d[:, None]
    try:
        if np.linalg.cond(Gs) > 1e12:
            raise np.linalg.LinAlgError
        return np.linalg.solve(Gs, b / scale) / scale
    except np.linalg.LinAlgError:
        return fallback()


def inverse_curvature(
    J: np.ndarray, rcond: float = 1e-12, nuisance: np.ndarray | None = None
) -> np.ndarray:
    """(JᵀJ)⁻¹ with the columns scaled to unit norm first; an unidentifiable direction
    (a singular value below ``rcond`` of the largest) gets an **infinite** variance.

    A pseudo-inverse would set that variance to zero instead: a channel whose parameters
    trade off perfectly against another's (two MVs that move as one) would then look
    precisely known.

    ``nuisance``: the Jacobian columns of further parameters estimated from the same data
    (the noise model's); the result is then the block of J's parameters in the inverse of
    the whole curvature, [Jᵀ(I − P_N)J]⁻¹ with P_N the projection on those columns (the
    Frisch–Waugh form), so their uncertainty is carried into J's.
    """
    B = None
    if nuisance is not None and nuisance.shape[1]:
        NtN = nuisance.T @ nuisance
        NtJ = nuisance.T @ J
        B = solve_gram(NtN, NtJ, lambda: pinv_solve(NtN, NtJ))
    # the singular values and right vectors of J/d are those of its R factor: J = QR with
    # Q orthonormal gives J/d = Q (R/d), and the column norms d of J are those of R. No
    # n × p left factor and no scaled copy of J is formed, which on a year of data is 250
    # MB each
    if J.shape[0] > J.shape[1]:
        R = _r_factor(J, nuisance, B)
    else:
        R = J if B is None else J - nuisance @ B
    d = np.sqrt(np.einsum("ij,ij->j", R, R))
    d = np.where(d > 0, d, 1.0)
    R = R / d
    _, sv, vt = np.linalg.svd(R, full_matrices=False)
    ok = sv > rcond * sv[0] if sv.size else sv.astype(bool)
    inv_s2 = np.where(ok, 1.0 / np.where(ok, sv, 1.0) ** 2, np.inf)
    with np.errstate(invalid="ignore"):
        cov = (vt.T * inv_s2) @ vt
    # a parameter touched by an unidentifiable direction has an infinite variance
    weak = np.any(~ok[:, None] & (np.abs(vt) > 1e-8), axis=0)
    cov = np.where(np.isnan(cov), np.inf, cov)
    cov[weak, :] = np.inf
    cov[:, weak] = np.inf
    return cov / np.outer(d, d)


def _r_factor(
    J: np.ndarray, N: np.ndarray | None = None, B: np.ndarray | None = None
) -> np.ndarray:
    """R of J = QR (up to the signs of its rows), or of J − N B when ``B`` is given. On a
    long record block by block: the R of each block of rows stacked under the R so far (a
    tall-skinny QR), so that LAPACK never copies the whole of J (300 MB on a year of 10-s
    data)."""
    if J.shape[0] <= LONG_RECORD:
        return np.linalg.qr(J if B is None else J - N @ B, mode="r")

    def block(a: int) -> np.ndarray:
        rows = J[a : a + LAG_BLOCK]
        return rows if B is None else rows - N[a : a + LAG_BLOCK] @ B

    return _tsqr(block, J.shape[0], J.shape[1])


def _tsqr(block, n: int, p: int) -> np.ndarray:
    """R factor of the n × p matrix whose rows from a on are ``block(a)`` (`LAG_BLOCK` of
    them): the R of each block stacked under the R so far (a tall-skinny QR)."""
    R = np.zeros((0, p))
    for a in range(0, n, LAG_BLOCK):
        R = np.linalg.qr(np.vstack([R, block(a)]), mode="r")
    return R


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
    shape, and an integrating one moves only its reference's pole)."""
    return e.mismatched(rho, alpha, dtheta, integrating).discretize(ts).filter(u)


def mode_response(k: float, alpha: float, theta: float, ts: float, u: np.ndarray) -> np.ndarray:
    """Output of one first-order mode k e^{−θs}/(s+α) for a held input ``u`` from rest."""
    return Element.fitted(k, alpha, theta).discretize(ts).filter(u)


#: Rows of data per block of `RowModel.lagged` (a block's lag matrix of 50 shifts: 6.5 MB).
LAG_BLOCK = 2**14

#: Memory the cached channel responses of one row model may take (a year of 10-s samples
#: is 25 MB per response).
CACHE_BYTES = 64 * 2**20


class RowModel:
    """Prediction of one row for given channel parameters, prefiltered by A(q).

    Parameters are held as, per channel c, (ρ_c, s_c, Δθ_c) with s_c = log α_p for a
    channel whose model has a pole and s_c = α_p for an integrating one (bounded at 0).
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
        return x if self.ar.size == 1 and self.ar[0] == 1.0 else signal.lfilter(self.ar, [1.0], x)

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
        e, j = self.el[c], self.cols[c]
        a = self.alpha_of(c, s)
        ig = self.integrating[c]
        out = self._filter(
            [response(e, 1.0, a, dtheta, self.ts, u[:, j], ig) for u in self.data.u]
        )
        # a few responses per channel, and at most `CACHE_BYTES` of them on long records
        # (but always the current one of every channel and two more)
        room = max(len(self.cols) + 2, CACHE_BYTES // max(out.nbytes, 1))
        while len(self._cache) >= min(8 * len(self.cols), room):
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = out
        return out

    def raw_basis(self, c: int, s: float, dtheta: float) -> list[np.ndarray]:
        """Per segment, A(q)·φ_c before the warm-up is cut off (the start of `shifted`)."""
        e, j = self.el[c], self.cols[c]
        a = self.alpha_of(c, s)
        return [
            self._prefilter(response(e, 1.0, a, dtheta, self.ts, u[:, j], self.integrating[c]))
            for u in self.data.u
        ]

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
            for a in range(st, L, LAG_BLOCK):
                b = min(a + LAG_BLOCK, L)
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


def ar_fit(v: list[np.ndarray], skip: int, max_order: int) -> np.ndarray:
    """AR polynomial [1, a_1 … a_p] of the residual series by least squares, p by BIC.

    Every order is fitted on the same samples (each segment from ``skip + max_order`` on),
    all from one Gram matrix of the lagged series, G[i, k] = Σ x(n − i) x(n − k), summed
    over blocks of rows: no n × p lag matrix (256 MB on a year of 10-s samples) is formed.
    """
    P = max_order
    segs = [x[skip:] for x in v if x.size - skip > 4 * P + 10]
    if not segs:
        return np.array([1.0])
    G = np.zeros((P + 1, P + 1))
    for x in segs:
        lags = sliding_window_view(x, P + 1)  # row m: x(m) … x(m + P)
        for a in range(0, lags.shape[0], LAG_BLOCK):
            B = np.ascontiguousarray(lags[a : a + LAG_BLOCK, ::-1])  # column i: x(n − i)
            G += B.T @ B
    n_tot = sum(x.size - P for x in segs)
    best, best_bic = np.array([1.0]), math.inf
    for p in range(P + 1):
        coef = np.zeros(0)
        if p:
            Gp, g = G[1 : p + 1, 1 : p + 1], G[1 : p + 1, 0]
            coef = solve_gram(Gp, g, lambda Gp=Gp, g=g: pinv_solve(Gp, g))
        rss = float(G[0, 0] - coef @ G[1 : p + 1, 0])
        bic = n_tot * math.log(max(rss, 1e-300) / n_tot) + p * math.log(n_tot)
        if bic < best_bic:
            best_bic, best = bic, np.concatenate([[1.0], -coef])
    return best


#: The windows of past lags (samples) the residual is tested against: the short one is
#: sensitive to misfit within the channels' delays and first moves, the long one to misfit
#: over their settling (a first-order element fitted to a higher-order response).
INPUT_LAGS = (25, 100)


def input_correlation(model: RowModel, r: np.ndarray, lags: tuple[int, ...] = INPUT_LAGS) -> float:
    """p-value that the residual is uncorrelated with every MV of the row at lags 1…L, for
    each window L in ``lags``.

    The residual of a right model is uncorrelated with past inputs even in closed loop (an
    input at t − k depends on the noise up to t − k only); a correlation means the model
    structure does not fit (Ljung, *System Identification*, §16.6). For each MV, prefiltered
    like the residual, the correlations r = (r_1 … r_L) of a white residual have
    covariance P/N with P the Toeplitz matrix of the MV's own autocorrelation, so
    N rᵀP⁻¹r ~ χ²(L) (directions of P below 1e-6 of its largest eigenvalue are left out,
    and with them degrees of freedom). N Σ r_k² ~ χ²(L) holds only for a white MV: with
    the mill's closed-loop MVs under a 30-min PRBS it rejected the *true* parameters at
    p < 0.01 in 7 of 24 rows (60 h) and withheld rows that fitted as well as the truth.
    The smallest p-value over the MVs and windows is Bonferroni-corrected. The long
    window is what sees a first-order element's misfit on the nonlinear circuit's JT row
    (p < 0.002 in 9 of 10 days of PRBS where 25 lags gave 0.004–0.52).
    """
    e = r - r.mean()
    n = e.size
    windows = [L for L in lags if n >= 4 * L]
    if not windows:
        return math.nan
    top = max(windows)
    se = math.sqrt(float(np.dot(e, e)))
    p_min, tests = 1.0, 0
    for j in model.cols:
        u = model._filter([x[:, j] for x in model.data.u])
        u = u - u.mean()
        su = math.sqrt(float(np.dot(u, u)))
        if su == 0 or se == 0:
            continue
        rk = np.array([np.dot(e[k:], u[:-k]) for k in range(1, top + 1)]) / (se * su)
        acf = np.array([np.dot(u[k:], u[: u.size - k]) for k in range(top)]) / (su * su)
        for L in windows:
            w, V = np.linalg.eigh(linalg.toeplitz(acf[:L]))
            keep = w > 1e-6 * w.max()
            q = V[:, keep].T @ rk[:L]
            stat = n * float(np.sum(q**2 / w[keep]))
            p_min = min(p_min, float(stats.chi2.sf(stat, int(keep.sum()))))
            tests += 1
    return min(1.0, p_min * max(tests, 1))


#: The extra modes of the element-form test, as multiples of each channel's fitted pole:
#: faster ones, where a white dither's information lies and where a first-order element
#: fitted to slow step tests errs (slower modes show over the settling, which the
#: long window of the past-input test covers).
FORM_POLES = (10.0, 3.0)


#: Where `break_test` tries a change: these shares of the record.
BREAK_AT = (0.25, 0.5, 0.75)


def break_test(
    model: RowModel, theta: np.ndarray, J: np.ndarray, sigma2: float, integrating: bool = False
) -> float:
    """p-value that the row's channel parameters held over the whole record (a score test
    for a change at a quarter, half or three quarters of it, Bonferroni over the three).

    The alternative: every channel's gain ρ takes another value after the split, its
    Jacobian column there added to the fit linearised at the optimum; the drop in cost
    over σ² is χ²(rank) without a change (Lagrange multiplier test, the Chow test's score
    form). Only gains: they enter linearly, while a pole on its bound or a delay at a
    kink has a score of its own at the optimum. ``integrating`` chooses the gains tested:
    those of the channels with a pole (False), or of the integrating channels (True),
    whose regressor, the integral of an MV the loop moves, is not stationary, so that the
    χ² reference holds only roughly and the caller judges them at a stricter level. A plant
    that changes within the record is fitted as an average of before and after, with an
    interval as narrow as a constant plant's: a gain ×1.3 ramped in half way came out
    1.19 [1.16, 1.23]."""
    n, p = J.shape
    if not sigma2 > 0 or n < 8 * p:
        return math.nan
    r = model.residual_full(theta)
    # a parameter on its bound (an integrating pole at 0, a delay at θ_p = 0) is held
    # there: its column's score is not 0 at the optimum, and would pass as a change
    lo, hi = _full_bounds(model, theta.size)
    free = [m for m in range(p) if not (theta[m] <= lo[m] + 1e-9 or theta[m] >= hi[m] - 1e-9)]
    Jf = J[:, free]
    G = Jf.T @ Jf
    best = 1.0
    # an integrating channel's gain apart: its score's χ² holds only roughly (p = 2.5e-5
    # on one of 100 matched JT rows), so it has its own level (`_pmr`)
    gains = [3 * c for c in range(len(model.cols)) if model.integrating[c] == integrating]
    if not gains:
        return math.nan
    for share in BREAK_AT:
        k = int(share * n)
        Ja = J[k:, gains]
        g = Ja.T @ r[k:]
        C = Jf[k:].T @ Ja  # Jᵀ J_after
        A = Ja.T @ Ja - C.T @ pinv_solve(G, C)
        rank = int(np.linalg.matrix_rank(A, hermitian=True))
        if rank == 0:
            continue
        stat = float(g @ np.linalg.pinv(A, hermitian=True, rcond=1e-10) @ g) / sigma2
        best = min(best, float(stats.chi2.sf(stat, rank)))
    return min(1.0, best * len(BREAK_AT))


def form_test(model: RowModel, theta: np.ndarray, J: np.ndarray, sigma2: float) -> float:
    """p-value that every channel has the model's element form (a score test).

    Per channel, the response of its MV through modes 10× and 3× faster than the fitted
    pole (`FORM_POLES`; an integrating channel: one mode at the MPC's horizon of 20 samples),
    with the fitted gain and delay, is added to the fit linearised at the optimum; the
    drop in cost, over σ², is χ²(k) when those modes are absent (Lagrange multiplier
    test; Ljung, *System Identification*, §16.4). A first-order element fitted to a
    response with a fast and a slow part passes the residual tests, because other
    parameters absorb the misfit, and names directions that depend on the band the data
    excite: on the nonlinear circuit under the dither the JT row gave JT/CFF gain 0.57–0.78
    and τ 0.32–0.42 where step tests give 1 and 1, which this test sees at p ≤ 0.006 in
    10 of 10 days (a mode 4× faster and one 4× slower: 7 of 10).
    """
    modes = []
    for c in range(len(model.cols)):
        a = model.alpha_of(c, theta[3 * c + 1])
        integ = model.integrating[c] or not a > 0
        modes += [
            (c, ap) for ap in ([1.0 / (20 * model.ts)] if integ else [f * a for f in FORM_POLES])
        ]
    if not modes or not sigma2 > 0:
        return math.nan

    def column(m: int) -> np.ndarray:
        c, ap = modes[m]
        e, j = model.el[c], model.cols[c]
        th = e.theta + theta[3 * c + 2]
        return model._filter([mode_response(e.k, ap, th, model.ts, u[:, j]) for u in model.data.u])

    return _score_p(model, theta, J, sigma2, len(modes), column)


def omitted_test(model: RowModel, theta: np.ndarray, J: np.ndarray, sigma2: float) -> dict:
    """Per MV of ``RowData.empty`` (those the row has no element for, that move), the p-value
    that the CV does not respond to it (a score test of the channel the model leaves out;
    Bonferroni over the MVs tested).

    Each MV's response through a unit first-order mode at the row's slowest and fastest
    fitted pole (an integrating row: one mode at the MPC's horizon of 20 samples), with
    the row's shortest fitted delay, is
    added to the fit linearised at the optimum; the drop in cost over σ² is χ²(k) when
    the CV does not respond to it (Lagrange multiplier test). A channel the plant has and
    the model lacks is otherwise absorbed by the row's channels whose MVs move with it: a
    furnace whose O₂ responds to FEED (gain 0.01 %/(t/h), τ 4 min) against a model without
    O2/FEED fitted matched O2/FUEL `lower` 0.862 [0.821, 0.903], every residual test passed.
    """
    empty = model.data.empty
    if not empty or not sigma2 > 0:
        return {}
    poles = [model.alpha_of(c, theta[3 * c + 1]) for c in range(len(model.cols))]
    poles = [a for a, integ in zip(poles, model.integrating, strict=True) if not integ and a > 0]
    poles = sorted({min(poles), max(poles)}) if poles else [1.0 / (20 * model.ts)]
    delay = max(min(e.theta + theta[3 * c + 2] for c, e in enumerate(model.el)), 0.0)
    out = {}
    for j in empty:

        def column(m: int, j: int = j) -> np.ndarray:
            a = poles[m]
            return model._filter(
                [mode_response(a, a, delay, model.ts, u[:, j]) for u in model.data.u]
            )

        p = _score_p(model, theta, J, sigma2, len(poles), column)
        if math.isfinite(p):
            out[j] = min(1.0, p * len(empty))
    return out


def _score_p(model: RowModel, theta: np.ndarray, J: np.ndarray, sigma2: float, k: int,
             column) -> float:  # fmt: skip
    """p-value of the Lagrange multiplier test of adding the ``k`` columns ``column(m)``
    to the fit linearised at ``theta`` (Jacobian ``J``): the drop in cost over σ², χ²."""
    # the score test from inner products only: at most two n-long columns at a time (a
    # year of 10-s samples holds 25 MB per column; the pairs are computed again)
    r = model.residual_full(theta)
    XtX, JtX, Xr = np.zeros((k, k)), np.zeros((J.shape[1], k)), np.zeros(k)
    for m in range(k):
        x = column(m)
        JtX[:, m], Xr[m], XtX[m, m] = J.T @ x, x @ r, x @ x
        for q in range(m):
            XtX[m, q] = XtX[q, m] = x @ column(q)
    G, Jr = J.T @ J, J.T @ r
    B = solve_gram(G, JtX, lambda: pinv_solve(G, JtX))
    A = XtX - JtX.T @ B  # the modes' Gram with J's columns projected out
    g = Xr - B.T @ Jr
    d = np.sqrt(np.maximum(np.diag(A), 0.0))
    ok = d > 1e-9 * max(float(np.sqrt(np.max(np.diag(XtX)))), 1e-300)
    if not ok.any():
        return math.nan
    A, g, d = A[np.ix_(ok, ok)], g[ok], d[ok]
    w, V = np.linalg.eigh(A / np.outer(d, d))
    keep = w > 1e-8 * w.max()
    drop = float(np.sum((V[:, keep].T @ (g / d)) ** 2 / w[keep]))
    return float(stats.chi2.sf(drop / sigma2, int(keep.sum())))


def ljung_box(e: np.ndarray, lags: int = 20, n_params: int = 0) -> float:
    """p-value of the Ljung–Box test that ``e`` is white (Ljung & Box, 1978)."""
    e = e - e.mean()
    n = e.size
    if n < 3 * lags:
        return math.nan
    denom = float(np.dot(e, e))
    if denom <= 0:
        return math.nan
    r = np.array([np.dot(e[k:], e[:-k]) / denom for k in range(1, lags + 1)])
    q = n * (n + 2) * float(np.sum(r**2 / (n - np.arange(1, lags + 1))))
    return float(stats.chi2.sf(q, max(lags - n_params, 1)))


def _delay_grid(model: RowModel, eta: np.ndarray, sweeps: int = 2) -> np.ndarray:
    """Coordinate-wise search of each channel's Δθ over whole samples (others held)."""
    eta = eta.copy()
    for _ in range(sweeps):
        for c, e in enumerate(model.el):
            grid = _whole_samples(-e.theta, _longest(e, model.ts, 20), model.ts)
            eta[2 * c + 1] = grid[int(np.argmin(_grid_costs(model, eta, c, grid)))]
    return eta


def _grid_costs(model: RowModel, eta: np.ndarray, c: int, grid: np.ndarray) -> np.ndarray:
    """The row's cost (variable projection, `RowModel.project`) at each trial Δθ_c in ``grid``.

    At whole-sample points from inner products: with X_o the other columns (their
    channels' responses and the constants) and x_k the channel's response shifted by k
    samples, the least squares on [X_o, x_k] has the Gram matrix
    [[X_oᵀX_o, X_oᵀx_k], [x_kᵀX_o, x_kᵀx_k]], all of whose blocks come from one pass over
    the data (`RowModel.lagged`); the rest, and any point
    whose Gram matrix is too singular, by the projection itself.
    """
    ts = model.ts
    costs = np.full(grid.size, np.nan)
    whole = np.abs(grid / ts - np.round(grid / ts)) < 1e-9
    if whole.any():
        others = [model.basis(m, eta[2 * m], eta[2 * m + 1]) for m in range(len(model.cols))]
        X_o = np.column_stack([*others[:c], *others[c + 1 :], model.nuisance(eta[0::2])])
        t = model.target
        ks = np.rint(grid[whole] / ts).astype(int)
        m0 = int(ks.min())
        raw = model.raw_basis(c, eta[2 * c], m0 * ts)
        (C_o, C_t), S = model.lagged([raw], [X_o, t], int(ks.max()) - m0 + 1)
        G_oo, b_o, tt = X_o.T @ X_o, X_o.T @ t, float(t @ t)
        G = np.zeros((X_o.shape[1] + 1,) * 2)
        G[:-1, :-1] = G_oo
        for n, k in zip(np.flatnonzero(whole), ks - m0, strict=True):
            G[:-1, -1] = G[-1, :-1] = C_o[:, 0, k]
            G[-1, -1] = S[0, 0, k]
            b = np.append(b_o, C_t[0, 0, k])
            try:
                costs[n] = max(tt - float(b @ solve_gram(G, b, _singular)), 0.0)
            except np.linalg.LinAlgError:
                pass
    for n in np.flatnonzero(np.isnan(costs)):
        trial = eta.copy()
        trial[2 * c + 1] = grid[n]
        costs[n] = float(np.sum(model.project(trial)[1] ** 2))
    return costs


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


def _refine(model: RowModel, eta0: np.ndarray) -> np.ndarray:
    """Nonlinear least squares over η with ρ and the constants projected out (on a long
    record `_gauss_newton`, which holds one Jacobian instead of scipy's half dozen)."""
    if model.target.size > LONG_RECORD:
        return _gauss_newton(model, eta0)
    lo, hi = _bounds(model)
    x0 = np.clip(eta0, lo + 1e-12, hi - 1e-12)
    sol = optimize.least_squares(
        lambda eta: model.project(eta)[1],
        x0,
        bounds=(lo, hi),
        method="trf",
        x_scale="jac",
        # stop when the cost moves by less than about 0.002 σ²: far below what the
        # intervals resolve, and a third of the evaluations of the default 1e-8
        ftol=min(1e-6, 0.004 / max(model.target.size, 1)),
        xtol=1e-10,
    )
    return sol.x


def _gauss_newton(model: RowModel, eta: np.ndarray, steps: int = 30) -> np.ndarray:
    """Damped Gauss–Newton on η: the step from the Jacobian of the full parameter vector
    (`_jacobian`, one n × p array), halved until the cost falls, η kept within its
    bounds; it stops when the cost moves by less than about 0.002 σ² (as `_refine`)."""
    lo, hi = _bounds(model)
    nc = len(model.cols)
    eta = np.clip(eta, lo + 1e-12, hi - 1e-12)
    beta, r = model.project(eta)
    cost = float(np.sum(r**2))
    tol = 0.002 * cost / max(r.size, 1)
    nl = [3 * c + k for c in range(nc) for k in (1, 2)]  # positions of η in θ
    for _ in range(steps):
        theta = np.concatenate(
            [np.ravel([[beta[c], eta[2 * c], eta[2 * c + 1]] for c in range(nc)]), beta[nc:]]
        )
        J = _jacobian(model, theta)
        step = lstsq(J, -r)[nl]
        del J
        for _half in range(12):
            trial = np.clip(eta + step, lo + 1e-12, hi - 1e-12)
            b_t, r_t = model.project(trial)
            c_t = float(np.sum(r_t**2))
            if c_t <= cost:
                break
            step = step / 2
        else:
            return eta
        moved = cost - c_t
        eta, beta, r, cost = trial, b_t, r_t, c_t
        if moved < tol:
            break
    return eta


def _best_start(model: RowModel, eta0: np.ndarray) -> np.ndarray:
    """A local fit from a delay grid and, when needed, one from the model's own parameters.

    The coordinate-wise grid over whole-sample delays puts each delay in the right
    sample interval (the cost has kinks at whole samples that a local search does not
    cross well). When that fit leaves residuals that are not white (Ljung–Box p < 0.01) a
    second start from the model's parameters is tried and the lower cost wins: with
    closed-loop MVs that move together (one set-point step) the grid can trade one
    channel's delay for another's.
    """
    first = _refine(model, _delay_grid(model, eta0))
    r = model.project(first)[1]
    if ljung_box(r) >= 0.01:
        return first
    second = _refine(model, eta0)
    return second if np.sum(model.project(second)[1] ** 2) < np.sum(r**2) else first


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


def _scan_delay(
    model: RowModel,
    theta: np.ndarray,
    J: np.ndarray,
    c: int,
    grid: np.ndarray,
    fixed: tuple[int, ...] = (),
) -> np.ndarray:
    """Profile cost (SSR − SSR at θ̂) of Δθ_c over a whole-range grid, linearised in the others.

    At each trial delay the channel's own ρ_c and α_p columns are recomputed there; the other
    parameters enter through their Jacobian at the optimum, and everything is solved by
    least squares, so far-away local minima of a weakly excited channel are seen too.
    ``fixed``: indices of θ held where they are (not among the others).
    """
    k_rho, k_s, k_d = 3 * c, 3 * c + 1, 3 * c + 2
    others = [m for m in range(theta.size) if m not in (k_rho, k_s, k_d, *fixed)]
    base = model.residual_full(theta)
    ssr0 = float(base @ base)
    rho, s = theta[k_rho], theta[k_s]
    base -= rho * J[:, k_rho]  # residual without channel c (J[:, k_rho] = −basis)
    project_out = _complement(J, others)
    base = project_out(base)  # the others projected out once
    hs = 1e-4 * max(abs(s), 1.0) if not model.integrating[c] else 1e-4 * max(s, 1e-3)
    ts = model.ts
    whole = np.abs(grid / ts - np.round(grid / ts)) < 1e-9
    m0 = int(np.rint(grid[whole].min() / ts)) if whole.any() else 0
    # the channel's columns at Δθ = m0 samples: the response φ and ρ ∂φ/∂s (a difference
    # of responses, formed before any shift); whole samples more are shifts of them
    raw = model.raw_basis(c, s, m0 * ts)
    up = model.raw_basis(c, s + hs, m0 * ts)
    pole = [rho * (b - a) / hs for a, b in zip(raw, up, strict=True)]
    del up
    out = np.full(grid.size, np.nan)
    gram = _GramScan(J, others, base) if J.shape[0] > LONG_RECORD and others else None
    if gram is not None:
        # a long record: every point from inner products, the whole-sample ones from one
        # pass over J (`RowModel.lagged`): no n × 2 projected copy
        ks = np.rint(grid[whole] / ts).astype(int) - m0
        if ks.size:
            (CJ, Cb), S = model.lagged([raw, pole], [J, base], int(ks.max()) + 1)
            for n, k in zip(np.flatnonzero(whole), ks, strict=True):
                ssr = gram.ssr(S[:, :, k], CJ[:, :, k], Cb[0, :, k])
                out[n] = math.nan if ssr is None else ssr - ssr0
        for n in np.flatnonzero(~whole):
            X = _channel_columns(model, c, rho, s, hs, grid[n])
            ssr = gram.ssr(X.T @ X, J.T @ X, X.T @ base)
            out[n] = math.nan if ssr is None else ssr - ssr0
    for n in np.flatnonzero(np.isnan(out)):  # the rest by projected least squares
        if whole[n]:
            k = int(np.rint(grid[n] / ts)) - m0
            X = np.column_stack([model.shifted(raw, k), model.shifted(pole, k)])
        else:
            X = _channel_columns(model, c, rho, s, hs, grid[n])
        X = project_out(X)
        coef = lstsq(X, base)
        out[n] = float(np.sum((base - X @ coef) ** 2)) - ssr0
    return out


def _channel_columns(model: RowModel, c: int, rho: float, s: float, hs: float, d: float):
    """[φ_c, ρ ∂φ_c/∂s] at Δθ_c = d (a fractional delay: filtered afresh, not cached)."""
    phi = model.shifted(model.raw_basis(c, s, d), 0)
    phi_h = model.shifted(model.raw_basis(c, s + hs, d), 0)
    return np.column_stack([phi, rho * (phi_h - phi) / hs])


class _GramScan:
    """The scan's least squares on a long record from inner products only: with the
    others' columns J_o projected out, SSR = ‖b‖² − gᵀ A⁻¹ g where g = Xᵀb and
    A = XᵀX − (J_oᵀX)ᵀ (J_oᵀJ_o)⁻¹ (J_oᵀX), from XᵀX, JᵀX and Xᵀb (`RowModel.lagged`):
    no n × 2 projected copy (``b`` has the others projected out already)."""

    def __init__(self, J: np.ndarray, cols: list[int], base: np.ndarray) -> None:
        self.cols, self.base = cols, base
        self.G = (J.T @ J)[np.ix_(cols, cols)]
        self.bb = float(base @ base)

    def ssr(self, XtX: np.ndarray, JtX: np.ndarray, g: np.ndarray) -> float | None:
        """SSR of ``base`` on X after the others, or None when the Gram is too singular."""
        C = JtX[self.cols]
        try:
            # the others' Gram may be singular (a pole at its bound): as `_complement`
            A = XtX - C.T @ solve_gram(self.G, C, lambda: pinv_solve(self.G, C))
            coef = solve_gram(A, g, _singular)
        except np.linalg.LinAlgError:
            return None
        return max(self.bb - float(g @ coef), 0.0)


def _singular():
    raise np.linalg.LinAlgError("ill-conditioned Gram matrix")


def _complement(J: np.ndarray, cols: list[int]):
    """x ↦ x with the columns ``cols`` of J projected out: through an orthonormal basis of
    them (QR) on ordinary records, through the Gram matrix on a long one (no n × p copy of
    the columns and no n × p basis: a year of 10-s samples holds 25 MB per column)."""
    if not cols:
        return lambda x: x
    if J.shape[0] <= LONG_RECORD:
        Q, _ = np.linalg.qr(J[:, cols])
        return lambda x: x - Q @ (Q.T @ x)
    G = (J.T @ J)[np.ix_(cols, cols)]

    def project_out(x: np.ndarray) -> np.ndarray:
        b = (J.T @ x)[cols]
        coef = solve_gram(G, b, lambda: qr_lstsq(J, x, cols))
        full = np.zeros((J.shape[1], *coef.shape[1:]))
        full[cols] = coef
        return x - J @ full

    return project_out


#: A channel whose delay interval is wider than this many samples can trade its delay
#: for another channel's (`_traded_delays`).
TRADE_WIDTH = 1.0


def _traded_delays(
    model: RowModel,
    theta: np.ndarray,
    J: np.ndarray,
    profiles: list,
    sigma2: float,
    zs: tuple,
) -> list:
    """The delay intervals of `_profile_delay`, widened where a delay trades for another's.

    Under a slow PRBS the MVs move together and a weakly determined channel's delay (a
    wide interval) can trade for a well determined one's across whole samples: on the
    mill at 24 h PSE/CFF's estimate sat 2–5 samples late and PSE/SFW's interval, its
    neighbours held near their estimates by the linearised profile, left out the truth
    (87 % coverage). So at each whole sample just outside a channel's interval the cost
    is also profiled with each wide partner's delay scanned over whole samples
    (`_trade_cost`); while that cost is below the limit, the interval reaches out one
    sample more. A partner's delay in a trade within the limit lies where its own profile
    is within it, so its scan covers its widest interval and a sample each side. Returns
    the profiles in the same form.
    """
    ts = model.ts
    ssr0 = float(np.sum(model.residual_full(theta) ** 2))
    grids = {}
    for p, levels in enumerate(profiles):
        lo, hi = levels[0]
        if hi - lo > TRADE_WIDTH * ts:
            lo, hi = levels[-1]
            first = max(math.floor(lo / ts) - 1, math.ceil(-model.el[p].theta / ts - 1e-9))
            last = min(math.ceil(hi / ts) + 1, math.floor(_longest(model.el[p], ts, 40) / ts))
            grids[p] = np.arange(first, last + 1) * ts
    out = []
    for c, levels in enumerate(profiles):
        partners = [(p, g) for p, g in grids.items() if p != c and g.size]
        if not partners:
            out.append(levels)
            continue
        costs: dict[int, float] = {}

        def cost(m: int, c=c, partners=partners, costs=costs) -> float:
            if m not in costs:
                costs[m] = _trade_cost(model, theta, J, c, m * ts, partners) - ssr0
            return costs[m]

        span = (-model.el[c].theta, _longest(model.el[c], ts, 40))
        out.append(
            [
                _reach_out(ci, cost, span, z * z * sigma2, ts)
                for ci, z in zip(levels, zs, strict=True)
            ]
        )
    return out


def _trade_cost(model: RowModel, theta: np.ndarray, J: np.ndarray, c: int, d: float, partners):
    """The row's least cost with Δθ_c held at ``d`` and each partner's delay scanned over
    its grid (`_scan_delay`, the other parameters linearised at θ̂): the lowest over the
    partners."""
    t = theta.copy()
    t[3 * c + 2] = d
    Jd = J.copy(order="F")
    _channel_jacobian(model, t, c, Jd)
    ssr = float(np.sum(model.residual_full(t) ** 2))
    best = math.inf
    for p, grid in partners:
        scan = _scan_delay(model, t, Jd, p, grid, fixed=(3 * c + 2,))
        best = min(best, float(np.nanmin(scan)) + ssr)
    return best


def _reach_out(ci: tuple, cost, span: tuple, limit: float, ts: float) -> tuple[float, float]:
    """Interval ``ci`` reaching out, one whole sample at a time within ``span``, while
    ``cost`` (of the whole sample m) stays below ``limit``; the new end where the cost
    crosses the limit between the last sample below it and the first above."""
    ends = list(ci)
    for side, sign in ((0, -1), (1, 1)):
        edge = ends[side]
        m = math.floor(edge / ts) if sign < 0 else math.ceil(edge / ts)
        if abs(m * ts - edge) < 1e-9 * ts:
            m += sign
        prev = None
        while span[0] <= m * ts <= span[1]:
            v = cost(m)
            if v > limit:
                if prev is not None:
                    ends[side] = crossing(prev[0], prev[1], m * ts, v, limit)
                break
            prev = (m * ts, v)
            m += sign
        else:
            if prev is not None:  # below the limit out to the search range
                ends[side] = span[side]
    return min(ends[0], ci[0]), max(ends[1], ci[1])


def _profile_delay(
    model: RowModel, theta: np.ndarray, J: np.ndarray, c: int, sigma2: float, zs: tuple
) -> tuple[list[tuple[float, float]], tuple[float, float]]:
    """Profile-likelihood intervals of Δθ_c: {Δθ : min SSR − SSR_min ≤ z² σ²}, one per z,
    and the lowest point of the whole-range scan (profile cost, Δθ): below 0, the fit is
    not at its minimum (`_row_fit` starts again from there).

    Near the optimum the other parameters take Gauss–Newton steps from it and the cost is
    evaluated with the full nonlinear model; a scan over the whole delay range (whole
    samples, `_scan_delay`) adds every other region below the limit, so the interval of a
    channel whose cost has several minima spans them all. At the bound θ_p = 0 the interval
    is closed by the bound. Each level is searched for itself (the direction level too).
    """
    ts = model.ts
    k = 3 * c + 2
    others = [m for m in range(theta.size) if m != k]
    G_oo = (J.T @ J)[np.ix_(others, others)]  # the others' columns of J, never copied
    ssr0 = float(np.sum(model.residual_full(theta) ** 2))
    limits = [z * z * sigma2 for z in zs]
    top = max(limits)
    lower_bound = -model.el[c].theta
    upper_bound = _longest(model.el[c], ts, 40)
    # the others' steps stay within the fit's bounds (a weakly excited channel's delay
    # could otherwise step past the dead time the package supports)
    lo, hi = _full_bounds(model, theta.size)

    def profile(d: float) -> float:
        t = theta.copy()
        t[k] = d
        best = math.inf
        for _ in range(3):
            r = model.residual_full(t)
            best = min(best, float(np.sum(r**2)))
            g = (J.T @ -r)[others]
            step = solve_gram(G_oo, g, lambda g=g: pinv_solve(G_oo, g))
            t[others] += step
            np.clip(t, lo, hi, out=t)
        return best - ssr0

    walks = []
    for sign, bound in ((-1.0, lower_bound), (1.0, upper_bound)):
        pts = [(theta[k], 0.0)]
        step = 0.05 * ts
        while pts[-1][1] <= top:
            d = pts[-1][0] + sign * step
            if (d - bound) * sign >= 0:
                pts.append((bound, profile(bound)))
                break
            pts.append((d, profile(d)))
            step = min(step * 1.5, ts)
        walks.append(pts)
    grid = _whole_samples(lower_bound, upper_bound, ts)
    scan = _scan_delay(model, theta, J, c, grid)
    intervals = [
        _interval_at(walks, grid, scan, lim, (lower_bound, upper_bound)) for lim in limits
    ]
    n = int(np.argmin(scan)) if scan.size else -1
    return intervals, ((float(scan[n]), float(grid[n])) if n >= 0 else (0.0, float(theta[k])))


#: The profile's first steps, in Wald standard errors of the log ratio (its crossings are
#: read on the root of the cost, exact where the cost is quadratic).
PROFILE_STEP = 1.5
#: The profile walks out to at most this many Wald standard errors of the log ratio (an
#: interval still open there is open: that side is not bounded by the data).
PROFILE_REACH = 12.0


def _profile_ratios(
    model: RowModel,
    theta: np.ndarray,
    cov_fixed: np.ndarray,
    cov: np.ndarray,
    c: int,
    sigma2: float,
    tol: Tolerances,
) -> tuple[list, list]:
    """Profile-likelihood intervals of the static-gain ratio K_p/K_m and of the
    time-constant ratio τ_p/τ_m of channel ``c``: [(95 % interval), (interval at the
    direction level)] each, or ``[]`` where the Wald interval stands.

    A ratio whose Wald relative standard error is above ``tol.max_relative_error`` is too
    weakly excited for that interval: the cost is far from quadratic in it (K_p/K_m =
    ρ α/α_p divides by a poorly known pole), and on a 3 × 3 mill at 24 h the Wald
    interval covers the two weakest gains 71–78 % of the time. Such a ratio used to be
    withheld whatever its estimate (an integrating JT/CFF gain of 0.37 ± 0.08 among them).
    It gets a profile instead when its Wald interval would decide its verdict (elsewhere
    the profile could only confirm ``inconclusive``, at a few tenths of a second each):
    the log ratio is fixed, every other parameter fitted again within the fit's bounds
    with the full nonlinear model (`_ratio_walk`), and the interval read where the cost
    has risen by z²σ². The noise model's coefficients stay fixed in the profile; the
    limit is scaled by the Wald variance ratio with and without them (``cov`` /
    ``cov_fixed``, at least 1) so their uncertainty is carried as in the Wald interval.
    Not on a long record (`LONG_RECORD`): scipy's fit keeps several n × p Jacobians,
    and a year's ratios are not weak.
    """
    k_rho, k_s = 3 * c, 3 * c + 1
    rho, s = theta[k_rho], theta[k_s]
    if rho == 0 or model.target.size > LONG_RECORD:
        return [], []
    integrating = model.integrating[c]
    log_am = 0.0 if integrating else math.log(model.el[c].alpha)
    # log K_p/K_m = log|ρ| + log α − s: gradient (1/ρ, −1); log τ_p/τ_m = log α − s; an
    # integrating channel's gain ratio is ρ itself (its pole is judged on its own bound,
    # and may be unidentifiable: its infinite variance must not enter as 0·∞)
    out = []
    for kind in ("gain",) if integrating else ("gain", "dynamics"):
        if kind == "gain" and integrating:
            var = float(cov[k_rho, k_rho]) / rho**2
            var_fixed = float(cov_fixed[k_rho, k_rho]) / rho**2
        else:
            grad = np.array([1.0 / rho, -1.0]) if kind == "gain" else np.array([0.0, -1.0])
            blk = np.ix_([k_rho, k_s], [k_rho, k_s])
            var = float(grad @ cov[blk] @ grad)
            var_fixed = float(grad @ cov_fixed[blk] @ grad)
        se = math.sqrt(var) if math.isfinite(var) and var > 0 else math.inf
        if kind == "dynamics":
            center = log_am - s
        else:
            center = math.log(abs(rho)) + (0.0 if integrating else log_am - s)
        if not (tol.max_relative_error < se < math.inf and var_fixed > 0) or not _wald_decides(
            kind, center, se, rho < 0, tol
        ):
            out.append([])
            continue
        # held fixed, the noise model's coefficients make the cost rise as σ²δ²/var_fixed:
        # the limit z²σ² var/var_fixed (≥ 1) reaches the Wald width z√var, which carries
        # their uncertainty
        scale = var / var_fixed
        limits = [z * z * sigma2 * scale for z in (tol.z, tol.z_direction)]
        walks = [
            _ratio_walk(model, theta, c, kind, center, sign * PROFILE_STEP * se, max(limits))
            for sign in (-1.0, 1.0)
        ]
        cis = [_walk_interval(walks, center, lim) for lim in limits]
        if kind == "gain" and rho < 0:
            cis = [(-hi, -lo) for lo, hi in cis]
        out.append(cis)
    return out[0], (out[1] if len(out) > 1 else [])


def edge_cost(model: RowModel, theta: np.ndarray, c: int, kind: str, value: float) -> float:
    """The rise in cost (SSR) from the optimum ``theta`` when channel ``c``'s static-gain
    ratio (``kind="gain"``; the integrator-gain ratio of an integrating channel) or
    time-constant ratio (``"dynamics"``) is held at ``value`` and every other parameter is
    fitted again, started from the model's own values (every gain ratio ±1 with the
    fitted sign, every pole and delay the model's; an integrating channel's pole at 0, a
    sum's at its reference's as `fit_row` starts it): the null from which the fit set out.

    A direction is only as sure as the data's rejection of its tolerance edge. The Wald
    interval and the profile walk both look from the optimum; when the row has another
    basin nearer the model they never see it. On a noisy mill day with PSE/CFF changed,
    the PSE row's optimum had PSE/CFF's pole 12× the model's and matched PSE/SFW at
    `lower` 0.668 [0.506, 0.831]; held at 0.95 and refitted from the model the cost rose
    by only 2.1 σ², against 9.5 for the direction level.
    """
    k_rho, k_s = 3 * c, 3 * c + 1
    integrating = model.integrating[c]
    log_am = 0.0 if integrating else math.log(model.el[c].alpha)
    lo, hi = _full_bounds(model, theta.size)
    null = theta.copy()
    for q, e in enumerate(model.el):
        null[3 * q : 3 * q + 3] = (
            math.copysign(1.0, theta[3 * q]) if theta[3 * q] else 1.0,
            (e.alpha if len(e.parts) > 1 else 0.0) if model.integrating[q] else math.log(e.alpha),
            0.0,
        )
    fixed = k_s if kind == "dynamics" else k_rho
    free = [m for m in range(theta.size) if m != fixed]

    def full(p: np.ndarray) -> np.ndarray:
        t = null.copy()
        t[free] = p
        if kind == "dynamics":
            t[k_s] = log_am - math.log(value)
        else:  # K_p/K_m = ρ α_m/α_p, so ρ = value · α_p/α_m
            t[k_rho] = value if integrating else value * math.exp(min(t[k_s] - log_am, 700.0))
        return t

    def jac(p: np.ndarray) -> np.ndarray:
        t = full(p)
        J = _jacobian(model, t)
        if kind == "gain" and not integrating:
            J[:, k_s] += t[k_rho] * J[:, k_rho]  # ∂ρ/∂s = ρ along the tie
        return J[:, free]

    f_lo, f_hi = lo[free], hi[free]
    sol = optimize.least_squares(
        lambda p: model.residual_full(full(p)),
        np.clip(null[free], f_lo + 1e-12, f_hi - 1e-12),
        jac=jac,
        bounds=(f_lo, f_hi),
        method="trf",
        x_scale="jac",
        ftol=min(1e-6, 0.004 / max(model.target.size, 1)),
    )
    ssr0 = float(np.sum(model.residual_full(theta) ** 2))
    return max(float(np.sum(model.residual_full(full(sol.x)) ** 2)) - ssr0, 0.0)


def _walk_interval(walks: list, center: float, limit: float) -> tuple[float, float]:
    """The ratio interval where the two walks out of the log-ratio optimum ``center``
    cross ``limit``, read on the root of the cost (linear in the log ratio where the cost
    is quadratic); a walk that never crosses leaves its side open (0 or ∞)."""
    ends = []
    for pts in walks:
        end = math.inf * math.copysign(1.0, pts[-1][0] - center)
        for (x0, v0), (x1, v1) in itertools.pairwise(pts):
            if v1 > limit:
                end = crossing(x0, math.sqrt(max(v0, 0.0)), x1, math.sqrt(v1), math.sqrt(limit))
                break
        ends.append(end)
    return tuple(math.exp(min(e, 700.0)) if e < math.inf else math.inf for e in ends)


def _wald_decides(kind: str, center: float, se: float, negative: bool, tol: Tolerances) -> bool:
    """Whether the Wald interval of a ratio (log ratio ``center`` ± ``se``; the gain's on
    the ratio itself, as `channel_verdicts` forms it) would give a verdict."""
    if not (se < 50 and abs(center) < 700):
        return False  # an interval this wide decides nothing (and e^x would overflow)
    r = math.exp(center)
    if kind == "gain":
        g = -r if negative else r
        ci = (g - tol.z * r * se, g + tol.z * r * se)
        return gain_verdict(g, *ci, tol) != INCONCLUSIVE
    ci = (r * math.exp(-tol.z * se), r * math.exp(tol.z * se))
    return time_constant_verdict(r, *ci, tol) != INCONCLUSIVE


def _ratio_walk(
    model: RowModel,
    theta: np.ndarray,
    c: int,
    kind: str,
    center: float,
    step0: float,
    top: float,
) -> list[tuple[float, float]]:
    """(log ratio, profile cost − SSR at θ̂) from the optimum out to ``top`` on one side.

    Each point is a bounded least-squares fit (scipy's trust-region reflective, with the
    analytic Jacobian of `_jacobian` along the tie) of every other parameter, started
    from the previous points' path. A Gauss–Newton step clipped to the bounds does not
    do: with a plant pole at α_p = 0 its clipped pole step drags the others' step, and on
    the mill's JT row it stalled at 1.7 × the limit where the minimum is 0.002 ×.
    """
    k_rho, k_s = 3 * c, 3 * c + 1
    sgn = 1.0 if theta[k_rho] > 0 else -1.0
    integrating = model.integrating[c]
    log_am = 0.0 if integrating else math.log(model.el[c].alpha)
    lo, hi = _full_bounds(model, theta.size)
    fixed = k_s if kind == "dynamics" else k_rho
    free = [m for m in range(theta.size) if m != fixed]
    ssr0 = float(np.sum(model.residual_full(theta) ** 2))

    def tie(t: np.ndarray, x: float) -> np.ndarray:
        if kind == "gain":
            t[k_rho] = sgn * math.exp(min(x if integrating else x - log_am + t[k_s], 700.0))
        else:
            t[k_s] = log_am - x
        return t

    def full(p: np.ndarray, x: float) -> np.ndarray:
        t = theta.copy()
        t[free] = p
        return tie(t, x)

    def jac(p: np.ndarray, x: float) -> np.ndarray:
        t = full(p, x)
        J = _jacobian(model, t)
        if kind == "gain" and not integrating:
            J[:, k_s] += t[k_rho] * J[:, k_rho]  # ∂ρ/∂s = ρ along the tie
        return J[:, free]

    f_lo, f_hi = lo[free], hi[free]
    pts, p = [(center, 0.0)], theta[free].copy()
    x, step, prev = center, step0, None
    while abs(x - center) < PROFILE_REACH / PROFILE_STEP * abs(step0):
        x = x + step
        if kind == "dynamics" and not lo[k_s] <= log_am - x <= hi[k_s]:
            break  # the pole's search range: that side stays open
        # warm start: the others extrapolated along the path from the last two points
        start = (
            p if prev is None else p + (p - prev[1]) * (x - pts[-1][0]) / (pts[-1][0] - prev[0])
        )
        sol = optimize.least_squares(
            lambda q, x=x: model.residual_full(full(q, x)),
            np.clip(start, f_lo + 1e-12, f_hi - 1e-12),
            jac=lambda q, x=x: jac(q, x),
            bounds=(f_lo, f_hi),
            method="trf",
            x_scale="jac",
            # the cost to about 0.01 σ²: the crossings are read at 3.8–9.5 σ²
            ftol=min(1e-6, 0.02 / max(model.target.size, 1)),
            xtol=1e-8,
        )
        prev = (pts[-1][0], p)
        p = sol.x
        f = 2 * float(sol.cost)
        pts.append((x, f - ssr0))
        if f - ssr0 > top:
            break
        step = step * 1.5 if len(pts) > 2 else step
    return pts


def _interval_at(walks, grid, scan, limit: float, bounds) -> tuple[float, float]:
    """The interval at one limit from the two walks out of the optimum and the scan."""
    ends = []
    for pts, bound in zip(walks, bounds, strict=True):
        end = bound
        for (d0, v0), (d1, v1) in itertools.pairwise(pts):
            if v1 > limit:
                end = crossing(d0, v0, d1, v1, limit)
                break
        ends.append(end)
    for n in np.flatnonzero(scan <= limit):
        # a region below the limit outside the local interval: reach out to its crossing
        if grid[n] < ends[0]:
            ends[0] = (
                grid[0] if n == 0 else crossing(grid[n], scan[n], grid[n - 1], scan[n - 1], limit)
            )
        elif grid[n] > ends[1]:
            last = n == grid.size - 1
            ends[1] = (
                grid[-1] if last else crossing(grid[n], scan[n], grid[n + 1], scan[n + 1], limit)
            )
    return ends[0], ends[1]


def _longest(e: Element, ts: float, more: int) -> float:
    """The largest Δθ searched: θ + ``more`` samples (a plant delay up to 2θ + ``more``
    samples), within the dead time the package supports (`MAX_DELAY_SAMPLES`)."""
    return min(e.theta + more * ts, MAX_DELAY_SAMPLES * ts - max(p.theta for p in e.parts))


def delay_grid_size(e: Element, ts: float) -> int:
    """How many whole-sample delays the fit scans for a channel of element ``e``."""
    return int(_whole_samples(-e.theta, _longest(e, ts, 20), ts).size)


def _whole_samples(lo: float, hi: float, ts: float) -> np.ndarray:
    return np.concatenate([[lo], np.arange(math.ceil(lo / ts), math.floor(hi / ts) + 1) * ts])


def crossing(d0: float, v0: float, d1: float, v1: float, limit: float) -> float:
    """Where the straight line through (d0, v0) and (d1, v1) reaches ``limit``."""
    if v1 == v0:
        return d1
    return d0 + (limit - v0) * (d1 - d0) / (v1 - v0)


def fit_row(
    elements: list[Element],
    cols: list[int],
    data: RowData,
    ts: float,
    integrating: list[bool],
    z: float = 1.96,
    noise_model: bool = True,
    z_direction: float | None = None,
    tol: Tolerances | None = None,
) -> RowFit:
    """Fit every channel of one row (the prediction-error fit of the module docstring).

    Parameters
    ----------
    elements : list of Element
        The model's elements of the fitted channels (the starting point of the fit).
    cols : list of int
        The MV index of each element.
    data : RowData
        The row's signals per segment.
    ts : float
        Sample time, model time unit.
    integrating : list of bool
        Per channel: the plant pole is fitted as α_p ≥ 0 (an integrating model channel)
        rather than as log α_p.
    z : float
        Normal quantile of the intervals (1.96 for 95 %).
    z_direction : float, optional
        Normal quantile of the delay interval a direction must clear (default ``z``).
    noise_model : bool
        Fit an autoregressive noise model (True) or take the noise as white.
    tol : Tolerances, optional
        The verdicts' tolerances: given, a gain or time-constant ratio too weakly
        estimated for its Wald interval (`_profile_ratios`) whose Wald interval would
        decide its verdict gets profile-likelihood intervals (``gain_ci``,
        ``dynamics_ci``); ``z`` and ``z_direction`` are then those of ``tol``.
    """
    if tol is not None:
        z, z_direction = tol.z, tol.z_direction
    z_direction = z if z_direction is None else z_direction
    # an integrating channel starts at α_p = 0, a sum of elements at its reference's pole
    # (its other parts' poles scale with it: at 0 they would all integrate)
    eta = np.ravel(
        [
            [(e.alpha if len(e.parts) > 1 else 0.0) if ig else math.log(e.alpha), 0.0]
            for e, ig in zip(elements, integrating, strict=True)
        ]
    )
    white = RowModel(elements, cols, data, ts, integrating)
    eta0 = eta
    eta = _best_start(white, eta)
    if not noise_model:
        return _row_fit(white, eta, z, z_direction, tol)
    ranked = _noise_model(white, eta, eta0, data)
    fit = _row_fit(*ranked[0], z, z_direction, tol)
    return replace(fit, noise_sensitive=_sensitivity(ranked, fit))


#: A row longer than this many samples (about 30 days of 10-s samples) is a long record:
#: the delay scan's projections go through Gram matrices instead of n × p copies.
LONG_RECORD = 2**18


def _noise_model(
    white: RowModel, eta: np.ndarray, eta0: np.ndarray, data: RowData
) -> list[tuple[RowModel, np.ndarray]]:
    """Rank noise models by BIC of the innovations, each candidate refitted (best first).

    Candidates: white noise; AR(p) on the residual; and (1 − q⁻¹)·AR(p), an integrated
    disturbance such as a drifting ore hardness, for which the levels carry no information
    and the fit starts again from the model's parameters too (a strong drift biases the
    white fit it would otherwise start from). Iterated prefiltering: the AR part is
    re-estimated once from the refitted residual.
    """
    cands = [(white, eta)]
    for d in (0, 1):
        if d == 1 and not _drifts(cands):
            break
        model, e = white, eta
        for _ in range(2):
            beta, _ = model.project(e)
            poly = _ar_poly(_raw_residual(model, e, beta), data.skip, d)
            if poly.size == 1 or (
                poly.size == model.ar.size and np.allclose(poly, model.ar, atol=1e-3)
            ):
                break
            model = RowModel(white.el, white.cols, data, white.ts, white.integrating, poly)
            starts = [e, eta0] if d == 1 and model is not white else [e]
            fits = [_refine(model, s0) for s0 in starts]
            e = min(fits, key=lambda f: float(np.sum(model.project(f)[1] ** 2)))
        if model is not white:
            cands.append((model, e))
            model.drop_cache()  # long records: one candidate's responses in memory at a time
    return sorted(cands, key=lambda c: _bic(*c))


#: Noise models whose BIC (over the whole record) is within this of the best are plausible
#: alternatives; a fit whose channel parameters move between them by more than
#: `SENSITIVITY_SD` of their standard errors depends on the noise model.
PLAUSIBLE_BIC, SENSITIVITY_SD = 10.0, 2.0


def _sensitivity(ranked: list, fit: RowFit) -> str:
    """Why the fit depends on the noise model ('' when the plausible alternatives agree)."""
    best_model, best_eta = ranked[0]
    n = best_model.target.size
    b0 = _bic(best_model, best_eta)
    for model, eta in ranked[1:]:
        if (_bic(model, eta) - b0) * n > PLAUSIBLE_BIC:
            continue
        beta, _ = model.project(eta)
        for c in range(len(fit.cols)):
            sd_rho, sd_d = np.sqrt(np.diag(fit.cov[c]))[[0, 2]]
            floor = 1e-3 * abs(fit.rho[c])  # far below any tolerance: rounding on clean data
            moved = abs(beta[c] - fit.rho[c]) > max(SENSITIVITY_SD * sd_rho, floor)
            moved |= abs(eta[2 * c + 1] - fit.dtheta[c]) > max(SENSITIVITY_SD * sd_d, model.ts)
            if not model.integrating[c] and fit.alpha[c] > 0:
                # the pole on a log scale: log α_p has standard error sd(α_p)/α_p
                sd_log = math.sqrt(max(fit.cov[c][1, 1], 0.0)) / fit.alpha[c]
                shift = abs(eta[2 * c] - math.log(fit.alpha[c]))
                moved |= shift > max(SENSITIVITY_SD * sd_log, 1e-3)
            if moved:
                return (
                    f"the fit depends on the noise model: with an AR({model.ar.size - 1}) noise "
                    f"model (almost as likely by BIC) the gain ratio of MV column "
                    f"{fit.cols[c] + 1} is {beta[c]:.3g} against {fit.rho[c]:.3g}, "
                    f"its delay change {eta[2 * c + 1] / model.ts:+.2f} against "
                    f"{fit.dtheta[c] / model.ts:+.2f} samples"
                )
    return ""


def _drifts(cands: list) -> bool:
    """Whether the levels' noise model has most of its power at low frequency: |A(1)| < 0.5,
    a noise gain above 2 at zero frequency (worth trying a differenced noise model)."""
    return len(cands) > 1 and abs(float(np.sum(cands[-1][0].ar))) < 0.5


def _ar_poly(resid: list[np.ndarray], skip: int, d: int) -> np.ndarray:
    """A(q) = (1 − q⁻¹)^d · AR(q), the AR part by BIC on the (differenced) residual."""
    series = resid if d == 0 else [np.diff(x) for x in resid]
    ar = ar_fit(series, max(skip - d, 0), AR_MAX_ORDER)
    return ar if d == 0 else np.convolve(ar, [1.0, -1.0])


def _bic(model: RowModel, eta: np.ndarray) -> float:
    """BIC per sample of a row fit: log σ²_e + k log N / N (k: noise-model order)."""
    r = model.project(eta)[1]
    n = max(r.size, 1)
    return math.log(max(float(np.sum(r**2)) / n, 1e-300)) + (model.ar.size - 1) * math.log(n) / n


#: A delay scan point this many σ² below the fit's cost restarts the fit from it.
RESTART_BELOW = 1.0


def _log_to_pole(blk: np.ndarray, alpha: float) -> np.ndarray:
    """D blk D with D = diag(1, α, 1): a (ρ, log α_p, Δθ) covariance in (ρ, α_p, Δθ),
    entry by entry (an infinite variance of an unidentifiable parameter stays infinite
    where a matrix product would spread 0·∞ = NaN over the block)."""
    d = np.array([1.0, alpha, 1.0])
    with np.errstate(invalid="ignore"):
        return blk * np.outer(d, d)


def _row_fit(
    model: RowModel,
    eta: np.ndarray,
    z: float,
    z_direction: float,
    tol: Tolerances | None = None,
    restart: bool = True,
) -> RowFit:
    """Covariance from the Gauss–Newton curvature, delay intervals from the profile.

    When a channel's delay scan finds a cost below the fit's (MVs that move together under
    a slow PRBS let one channel's delay trade for another's, and the fit can stop in the
    wrong trade: PSE/SFW's delay covered 68 % under a 30-min PRBS), the fit starts once
    more from that delay and the lower cost is kept."""
    beta, r = model.project(eta)
    nc = len(model.cols)
    theta = np.concatenate(
        [np.ravel([[beta[c], eta[2 * c], eta[2 * c + 1]] for c in range(nc)]), beta[nc:]]
    )
    J = _jacobian(model, theta)
    n_par = theta.size + model.ar.size - 1
    sigma2 = float(np.sum(r**2)) / max(r.size - n_par, 1)
    nuisance = _noise_columns(model, eta, beta)
    cov_full = sigma2 * inverse_curvature(J, nuisance=nuisance)
    cov = np.zeros((nc, 3, 3))
    alpha = np.zeros(nc)
    for c in range(nc):
        blk = cov_full[3 * c : 3 * c + 3, 3 * c : 3 * c + 3].copy()
        alpha[c] = model.alpha_of(c, theta[3 * c + 1])
        if not model.integrating[c]:
            # from (ρ, log α_p, Δθ) to (ρ, α_p, Δθ)
            blk = _log_to_pole(blk, alpha[c])
        cov[c] = blk
    found = [_profile_delay(model, theta, J, c, sigma2, (z, z_direction)) for c in range(nc)]
    profiles = [f[0] for f in found]
    worst = min(range(nc), key=lambda c: found[c][1][0]) if nc else -1
    if restart and nc and found[worst][1][0] < -RESTART_BELOW * sigma2:
        again = eta.copy()
        again[2 * worst + 1] = found[worst][1][1]
        again = _refine(model, again)
        if np.sum(model.project(again)[1] ** 2) < np.sum(r**2):
            return _row_fit(model, again, z, z_direction, tol, restart=False)
    if nc > 1 and J.shape[0] <= LONG_RECORD:
        profiles = _traded_delays(model, theta, J, profiles, sigma2, (z, z_direction))
    cov_fixed = cov_full if nuisance is None else sigma2 * inverse_curvature(J)
    ratios = [
        _profile_ratios(model, theta, cov_fixed, cov_full, c, sigma2, tol)
        if tol is not None
        else ([], [])
        for c in range(nc)
    ]
    return RowFit(
        cols=tuple(model.cols),
        rho=theta[0 : 3 * nc : 3].copy(),
        alpha=alpha,
        dtheta=theta[2 : 3 * nc : 3].copy(),
        cov=cov,
        delay_ci=tuple(p[0] for p in profiles),
        delay_ci_direction=tuple(p[1] for p in profiles),
        sigma=math.sqrt(sigma2),
        ar=model.ar,
        ljung_box_p=ljung_box(r, n_params=model.ar.size - 1),
        n_cost=int(r.size),
        input_correlation_p=input_correlation(model, r),
        form_p=form_test(model, theta, J, sigma2),
        break_p=break_test(model, theta, J, sigma2) if J.shape[0] <= LONG_RECORD else math.nan,
        break_integrating_p=(
            break_test(model, theta, J, sigma2, integrating=True)
            if J.shape[0] <= LONG_RECORD
            else math.nan
        ),
        omitted_p=omitted_test(model, theta, J, sigma2),
        edge=(
            (lambda c, kind, value: edge_cost(model, theta, c, kind, value) / sigma2)
            if tol is not None and J.shape[0] <= LONG_RECORD and sigma2 > 0
            else None
        ),
        gain_ci=tuple(tuple(g) for g, _ in ratios),
        dynamics_ci=tuple(tuple(d) for _, d in ratios),
    )


def _noise_columns(model: RowModel, eta: np.ndarray, beta: np.ndarray) -> np.ndarray | None:
    """Jacobian columns of the noise model's AR coefficients at the fit (None for white).

    The prefiltered residual is ε = D(q)(1 + Σ a_k q⁻ᵏ) v, with v the raw residual and
    D = 1 − q⁻¹ for a differenced noise model (else 1), so ∂ε/∂a_k = q⁻ᵏ D(q) v. In closed
    loop these columns correlate with those of the channels (the MVs carry the noise's
    past through the controller, most of all at low frequency), so the channel intervals
    must carry the noise model's uncertainty: taken as known, a slow disturbance's pole
    traded against the static gains gave intervals several times too narrow.
    """
    diff = model.ar.size > 1 and abs(float(np.sum(model.ar))) < 1e-9
    p = model.ar.size - 1 - int(diff)
    if p < 1:
        return None
    cols = []
    raw = [np.r_[v[:1], np.diff(v)] if diff else v for v in _raw_residual(model, eta, beta)]
    for k in range(1, p + 1):
        cols.append(model.shifted(raw, k))
    return np.column_stack(cols)


def _raw_residual(model: RowModel, eta: np.ndarray, beta: np.ndarray) -> list[np.ndarray]:
    """Unfiltered residual per segment for given parameters (the noise model's input)."""
    out = []
    nc = len(model.cols)
    for s, (u, y) in enumerate(zip(model.data.u, model.data.y, strict=True)):
        pred = np.zeros(y.size)
        for k, s_k in enumerate(model.const_segments):
            if s_k == s:
                pred += beta[nc + k]
        first = nc + len(model.const_segments)
        for k, (s_k, c, _) in enumerate(model.free_spec):
            if s_k == s:
                pred += beta[first + k] * model.free_column(k, eta[2 * c], raw=True)
        for c, e in enumerate(model.el):
            a = model.alpha_of(c, eta[2 * c])
            j, ig = model.cols[c], model.integrating[c]
            pred += beta[c] * response(e, 1.0, a, eta[2 * c + 1], model.ts, u[:, j], ig)
        out.append(y - pred)
    return out


def _plant_theta(plant: list[Element], model: list[Element], integrating: list[bool]) -> list:
    theta = []
    for c, (p, m) in enumerate(zip(plant, model, strict=True)):
        s = p.alpha if integrating[c] else math.log(max(p.alpha, 1e-300))
        theta += [p.k / m.k, s, p.theta - m.theta]
    return theta


def _channel_blocks(cov_full: np.ndarray, plant: list[Element], integrating: list[bool]):
    """(n_cols, 3, 3) covariances of (ρ, α_p, Δθ) from those of (ρ, s, Δθ)."""
    nc = len(plant)
    out = np.zeros((nc, 3, 3))
    for c in range(nc):
        blk = cov_full[3 * c : 3 * c + 3, 3 * c : 3 * c + 3]
        if not integrating[c]:
            blk = _log_to_pole(blk, plant[c].alpha)
        out[c] = blk
    return out


def row_fisher(
    plant: list[Element],
    model: list[Element],
    cols: list[int],
    data: RowData,
    ts: float,
    integrating: list[bool],
    sigma: float,
) -> np.ndarray:
    """Cramér–Rao bound of (ρ, α_p, Δθ) per channel at the true plant, white noise σ.

    The inverse Fisher information σ² (JᵀJ)⁻¹ of the row's output-error fit, with J the
    sensitivity of the prediction to every parameter at the plant's values on the
    recorded MVs; returns (n_cols, 3, 3) covariances.
    """
    rm = RowModel(model, cols, data, ts, integrating)
    theta = np.array(_plant_theta(plant, model, integrating) + [0.0] * rm.constants.shape[1])
    J = _jacobian(rm, theta)
    return _channel_blocks(sigma**2 * inverse_curvature(J), plant, integrating)


def row_sensitivity(
    plant: list[Element],
    model: list[Element],
    cols: list[int],
    u: np.ndarray,
    ts: float,
    integrating: list[bool],
) -> np.ndarray:
    """Sensitivity (n, 3·n_cols) of the row's output-error prediction to (ρ, s, Δθ) of
    each channel at the plant's values, on MV deviations ``u`` (n, n_in) from rest.

    Each column is demeaned (the fit's constant projected out). It is linear in ``u``: the
    sensitivity of a sum of inputs is the sum of their sensitivities, so the Fisher
    information of a mix of excitations is a weighted sum of JᵀJ of each.
    """
    rm = RowModel(model, cols, RowData([u], [np.zeros(len(u))], 0), ts, integrating)
    theta = np.array(_plant_theta(plant, model, integrating) + [0.0] * rm.constants.shape[1])
    J = _jacobian(rm, theta)[:, : 3 * len(cols)]
    return J - J.mean(axis=0)


def inverse_information(M: np.ndarray, rcond: float = 1e-12) -> np.ndarray:
    """M⁻¹ of a Fisher information (Gram) matrix, scaled to unit diagonal first; an
    unidentifiable direction (eigenvalue below rcond² of the largest) gets an infinite
    variance, as in `inverse_curvature`."""
    d = np.sqrt(np.clip(np.diag(M), 0.0, None))
    d = np.where(d > 0, d, 1.0)
    w, v = np.linalg.eigh(M / np.outer(d, d))
    ok = w > rcond**2 * max(float(w[-1]), 0.0) if w.size else w.astype(bool)
    ok &= w > 0
    inv = np.where(ok, 1.0 / np.where(ok, w, 1.0), np.inf)
    with np.errstate(invalid="ignore"):
        cov = (v * inv) @ v.T
    weak = np.any(~ok[:, None] & (np.abs(v.T) > 1e-8), axis=0)
    cov = np.where(np.isnan(cov), np.inf, cov)
    cov[weak, :] = np.inf
    cov[:, weak] = np.inf
    return cov / np.outer(d, d)


def information_covariance(
    M: np.ndarray, sigma: float, plant: list[Element], integrating: list[bool]
) -> np.ndarray:
    """(n_cols, 3, 3) covariances of (ρ, α_p, Δθ) from a row's information M = Σ JᵀJ
    (`row_sensitivity`) and white noise σ: the Cramér–Rao bound σ² M⁻¹."""
    return _channel_blocks(sigma**2 * inverse_information(M), plant, integrating)
