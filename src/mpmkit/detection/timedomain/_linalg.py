"""Linear algebra of the time-domain fit: least squares by QR or Gram matrices, blocked for
long records, and the inverse curvature of a Jacobian.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "crossing",
    "inverse_curvature",
    "inverse_information",
    "lstsq",
    "pinv_solve",
    "qr_lstsq",
    "solve_gram",
]


#: Rows of data per block of `RowModel.lagged` (a block's lag matrix of 50 shifts: 6.5 MB).
LAG_BLOCK = 2**14


#: A row longer than this many samples (about 30 days of 10-s samples) is a long record:
#: the delay scan's projections go through Gram matrices instead of n × p copies.
LONG_RECORD = 2**18


def lstsq(X: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least squares through the column-scaled normal equations (few columns, many rows).

    Orders of magnitude faster than an SVD for tall X; columns are scaled to unit norm so
    that the Gram matrix stays well conditioned for the solve, with an SVD fallback (on a
    long record the block QR of `qr_lstsq`: an SVD of X would copy it twice).

    Returns
    -------
    array
        x minimising |X x − y|.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(0).standard_normal((50, 3))
    >>> y = X @ np.array([1.0, -2.0, 0.5])
    >>> bool(np.allclose(lstsq(X, y), [1.0, -2.0, 0.5]))
    True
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
    rank-deficient X).

    Returns
    -------
    array
        x minimising |X[:, cols] x − y|.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(0).standard_normal((50, 3))
    >>> y = X @ np.array([1.0, -2.0, 0.5])
    >>> bool(np.allclose(qr_lstsq(X, y), [1.0, -2.0, 0.5]))
    True
    """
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
    of X below 1e-6 of the largest) dropped. No n × p copy, as an SVD of X would need.

    Returns
    -------
    array
        The solution x.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(0).standard_normal((50, 3))
    >>> y = X @ np.array([1.0, -2.0, 0.5])
    >>> bool(np.allclose(pinv_solve(X.T @ X, X.T @ y), [1.0, -2.0, 0.5]))
    True
    """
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
    without copying them.

    Returns
    -------
    array
        The solution x (that of ``fallback()`` when G is ill-conditioned).

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(0).standard_normal((50, 3))
    >>> y = X @ np.array([1.0, -2.0, 0.5])
    >>> bool(np.allclose(solve_gram(X.T @ X, X.T @ y, None), [1.0, -2.0, 0.5]))
    True
    """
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

    Returns
    -------
    (p, p) array
        The inverse curvature (without J's noise scale σ²).

    Examples
    --------
    >>> import numpy as np
    >>> J = np.random.default_rng(0).standard_normal((50, 2))
    >>> bool(np.allclose(inverse_curvature(J), np.linalg.inv(J.T @ J)))
    True
    >>> bool(np.isinf(inverse_curvature(np.column_stack([J[:, 0], J[:, 0]]))[0, 0]))
    True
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


def crossing(d0: float, v0: float, d1: float, v1: float, limit: float) -> float:
    """Where the straight line through (d0, v0) and (d1, v1) reaches ``limit``.

    Returns
    -------
    float
        The abscissa of the crossing (``d1`` on a flat line).

    Examples
    --------
    >>> crossing(0.0, 0.0, 2.0, 4.0, 1.0)
    0.5
    """
    if v1 == v0:
        return d1
    return d0 + (limit - v0) * (d1 - d0) / (v1 - v0)


def inverse_information(M: np.ndarray, rcond: float = 1e-12) -> np.ndarray:
    """M⁻¹ of a Fisher information (Gram) matrix, scaled to unit diagonal first; an
    unidentifiable direction (eigenvalue below rcond² of the largest) gets an infinite
    variance, as in `inverse_curvature`.

    Returns
    -------
    (p, p) array
        The covariance the information implies.

    Examples
    --------
    >>> import numpy as np
    >>> inverse_information(np.diag([4.0, 0.25]))
    array([[0.25, 0.  ],
           [0.  , 4.  ]])
    """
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
