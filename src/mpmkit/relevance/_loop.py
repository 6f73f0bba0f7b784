"""The MPC's loop as a linear system: its cost on an operating profile, and its stability.

With no constraint active the MPC of `mpmkit.control.MPC` is a linear controller. Its move
is the first block of ΔU = −H⁻¹ f (`MPC.unconstrained`), f = F_p p − F_r r, and the free
response p = P_x x̂ + P_u u_{k−1} + P_d (y − C x̂) (paper eq. 1, Fig. 2). With the
controller state ξ_k = (x̂_k, u_{k−1}) that is

    Δu_k = C_K ξ_k + D_y y_k + D_r r_k,   ξ_{k+1} = A_K ξ_k + B_y y_k + B_r r_k,

whatever the plant. Its frequency response K(z) = [K_y K_r] is computed once per model and
tuning (`LinearController`); a plant P(z) is then only its element responses at the same
frequencies, and the closed loop at each frequency is a small matrix inverse:

    Δu = M (K_y v + K_r r),   M = (I − K_y P̃)⁻¹,   P̃ = P / (1 − z⁻¹),
    e = r − y = (I − P̃ M K_r) r − (I + P̃ M K_y) v.

The cost is the MPC's own objective per sample, J = E[eᵀQe + ΔuᵀRΔu] (Q, R its weights),
for set-points r and output disturbances v with the spectra of the profile
(`mpmkit.relevance.OperatingProfile`), by Parseval: J = (1/π) ∫₀^π c(ω) dω. A frequency
integral does not see instability, so stability is the closed loop's eigenvalues
(`LinearController.stable`), screened first by the small-gain theorem (a change δ of one
channel keeps the loop stable while |δ N| < 1 at every frequency, N the nominal loop's map
from that output to that input).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpmkit.control import MPC
from mpmkit.models import ProcessModel
from mpmkit.relevance._channels import replace_element

__all__ = ["ChannelCost", "LinearController", "frequency_grid"]

#: Closed-loop eigenvalues above 1 + this are unstable. The model's near-integrators
#: (pole 1e-6 1/h on the mill) sit within 1e-8 of the unit circle inside the loop, where the
#: internal model runs open loop: they are the model's, not a loss of stability.
UNSTABLE_MARGIN = 1e-6

#: Small-gain screen: a change whose |δ N| stays below this at every grid frequency keeps
#: the loop stable without an eigenvalue check (below 1, for the gaps between grid points).
SMALL_GAIN = 0.8


def frequency_grid(n: int = 1024, low: float = 1e-6) -> np.ndarray:
    """Log-spaced frequencies from ``low`` to π rad/sample (1.5 % apart at n = 1024: the
    mill's and Wood–Berry's cost rises agree with a 4096-point grid to 0.1 % of the rise).

    Returns
    -------
    (n,) ndarray
        The frequencies, rad/sample.

    Examples
    --------
    >>> w = frequency_grid(512)
    >>> w.size, float(w[0]), round(float(w[-1]), 6)
    (512, 1e-06, 3.141593)
    """
    return np.geomspace(low, math.pi, n)


def _batched_response(A, B, C, D, z: np.ndarray, chunk: int = 256) -> np.ndarray:
    """C (zI − A)⁻¹ B + D at each z: (n_z, n_out, n_in), in chunks of ``chunk``."""
    n = A.shape[0]
    out = np.empty((z.size, C.shape[0], B.shape[1]), dtype=complex)
    eye = np.eye(n)
    for a in range(0, z.size, chunk):
        zz = z[a : a + chunk]
        X = np.linalg.solve(zz[:, None, None] * eye - A, np.broadcast_to(B, (zz.size, *B.shape)))
        out[a : a + chunk] = C @ X + D
    return out


@dataclass
class LinearController:
    """The unconstrained MPC of ``mpc`` as a linear controller, and its loop on any plant.

    Attributes
    ----------
    w : ndarray
        Frequencies, rad/sample (`frequency_grid`).
    Ky, Kr : ndarray, shape (n_w, nu, ny)
        Frequency responses from the measured outputs and from the set-points to Δu.
    q, r : ndarray
        The MPC's weights per CV and per MV (range-scaled, `MPCTuning.weights`).

    Examples
    --------
    >>> from mpmkit.control import MPC, MPCTuning
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> lc = LinearController.of(MPC(model, MPCTuning(horizon=40)))
    >>> lc.Ky.shape, lc.stable(model.G)
    ((1024, 2, 2), True)
    """

    mpc: MPC
    w: np.ndarray
    Ky: np.ndarray
    Kr: np.ndarray
    A_K: np.ndarray
    B_K: np.ndarray
    C_K: np.ndarray
    D_K: np.ndarray
    q: np.ndarray
    r: np.ndarray

    @classmethod
    def of(cls, mpc: MPC, w: np.ndarray | None = None) -> LinearController:
        """The controller of ``mpc`` at frequencies ``w`` (default `frequency_grid`)."""
        w = frequency_grid() if w is None else np.asarray(w, dtype=float)
        ss, nu, ny = mpc.ss, mpc.nu, mpc.ny
        nx = ss.n_states
        Px, Pu, Pd = np.split(mpc.P, [nx, nx + nu], axis=1)
        L = np.linalg.solve(mpc.H, np.eye(mpc.H.shape[0])[:, :nu]).T  # first rows of H⁻¹
        LF = L @ mpc.Fp
        Gx, Gu, Dy, Dr = -LF @ (Px - Pd @ ss.C), -LF @ Pu, -LF @ Pd, L @ mpc.Fr
        eye_u = np.eye(nu)
        A_K = np.block([[ss.A + ss.B @ Gx, ss.B @ (eye_u + Gu)], [Gx, eye_u + Gu]])
        B_K = np.block([[ss.B @ Dy, ss.B @ Dr], [Dy, Dr]])
        C_K, D_K = np.hstack([Gx, Gu]), np.hstack([Dy, Dr])
        K = _batched_response(A_K, B_K, C_K, D_K, np.exp(1j * w))
        q, r = mpc.tuning.weights(mpc.model)
        return cls(mpc, w, K[:, :, :ny], K[:, :, ny:], A_K, B_K, C_K, D_K, q, r)

    @property
    def model(self) -> ProcessModel:
        return self.mpc.model

    # -- plants ------------------------------------------------------------------------
    def plant_response(self, G) -> np.ndarray:
        """P(e^{jω}) of a transfer matrix ``G`` at the grid: (n_w, ny, nu)."""
        ts = self.model.sample_time
        ny, nu = G.shape
        P = np.zeros((self.w.size, ny, nu), dtype=complex)
        for i, j, e in G:
            if e is not None:
                P[:, i, j] = e.discretize(ts).freqresp(self.w / ts)
        return P

    def channel_response(self, element) -> np.ndarray:
        """One element's discrete response at the grid: (n_w,)."""
        ts = self.model.sample_time
        return element.discretize(ts).freqresp(self.w / ts)

    # -- the loop ----------------------------------------------------------------------
    def cost(self, P: np.ndarray, Fr: np.ndarray, Fv: np.ndarray | None = None) -> np.ndarray:
        """J per sample for plant responses ``P`` (..., n_w, ny, nu) under set-point shaping
        ``Fr`` and disturbance shaping ``Fv`` (n_w, ny) (diagonal filters of unit white
        noise). Returns an array of the leading shape of ``P``."""
        Pt = P / self._z1
        M = self.loop(P)
        PM = Pt @ M
        ny = P.shape[-2]
        c = _part(PM @ self.Kr, M @ self.Kr, Fr, self.q, self.r, np.eye(ny), -1.0)
        if Fv is not None:
            c = c + _part(PM @ self.Ky, M @ self.Ky, Fv, self.q, self.r, np.eye(ny), 1.0)
        return _integrate(c, self.w)

    def channel_cost(self, P0: np.ndarray, i: int, j: int, Fr: np.ndarray, Fv=None):
        """`cost` as a function of channel (i, j)'s response alone, the others at ``P0``
        (n_w, ny, nu): a `ChannelCost`, exact for any change of that channel."""
        return ChannelCost.of(self, P0, i, j, Fr, Fv)

    def nominal_gain(self, P: np.ndarray) -> np.ndarray:
        """N(e^{jω}): the nominal loop's map from an additive disturbance at the outputs to
        the inputs u, (n_w, nu, ny): the small-gain screen's loop."""
        return (self.loop(P) @ self.Ky) / self._z1

    @property
    def _z1(self) -> np.ndarray:
        """1 − z⁻¹ at the grid, shaped to divide (…, n_w, ·, ·) arrays."""
        return (1.0 - np.exp(-1j * self.w))[:, None, None]

    def loop(self, P: np.ndarray) -> np.ndarray:
        """M = (I − K_y P/(1 − z⁻¹))⁻¹ of the loop on plant responses ``P`` (…, n_w, ny, nu):
        Δu = M (K_y v + K_r r)."""
        return np.linalg.inv(np.eye(self.Ky.shape[1]) - self.Ky @ (P / self._z1))

    def stable_with(self, elements: dict, P: np.ndarray, P0: np.ndarray, N: np.ndarray) -> bool:
        """Whether the loop stays stable with the model's channels replaced by ``elements``
        ((i, j) → element; ``P`` their responses, ``P0`` the model's, ``N`` its
        `nominal_gain`): the small-gain screen first (one channel: the scalar loop it
        closes, |δ_ij N_ji|; several: the Frobenius norm of N Δ, above its 2-norm), the
        eigenvalues where it does not clear."""
        if not elements:
            return True
        if len(elements) == 1:
            ((i, j),) = elements
            gain = np.abs((P[:, i, j] - P0[:, i, j]) * N[:, j, i])
        else:
            gain = np.sqrt(np.sum(np.abs(N @ (P - P0)) ** 2, axis=(-2, -1)))
        if np.max(gain) < SMALL_GAIN:
            return True
        G = self.model.G
        for (i, j), e in elements.items():
            G = replace_element(G, i, j, e)
        return self.stable(G)

    def stable(self, G) -> bool:
        """Whether the loop of this controller on the plant ``G`` is stable: every
        eigenvalue of the closed loop within 1 + `UNSTABLE_MARGIN`."""
        return spectral_radius(self, G) <= 1.0 + UNSTABLE_MARGIN


@dataclass(frozen=True)
class ChannelCost:
    """The loop's cost with one channel (i, j) of the plant ``P0`` changed by δ(ω), as the
    rank-one update it is (Sherman–Morrison): with k = K_y e_i / (1 − z⁻¹),
    p = M₀ k, qᵀ = e_jᵀ M₀, g = p_j = N_ji and β = δ / (1 − δ g),

        M = M₀ + β p qᵀ,   P̃ M = P̃₀ M₀ + β (P̃₀ p + e_i / (1 − z⁻¹)) qᵀ,

    so each error and move map is its nominal one plus β times a rank-one term, and the
    cost density is c₀ + 2 Re(β X) + |β|² Y at every frequency: one multiply per draw and
    frequency instead of a loop inverse (`LinearController.cost`, which it equals to
    round-off; a test holds them together)."""

    w: np.ndarray
    p0: np.ndarray
    g: np.ndarray
    c0: np.ndarray
    x: np.ndarray
    y: np.ndarray

    @classmethod
    def of(cls, lc: LinearController, P0, i: int, j: int, Fr, Fv=None) -> ChannelCost:
        z1 = lc._z1[:, 0, 0]
        Pt0 = P0 / z1[:, None, None]
        M0 = lc.loop(P0)
        PM0 = Pt0 @ M0
        p = np.einsum("wab,wb->wa", M0, lc.Ky[:, :, i] / z1[:, None])
        qrow = M0[:, j, :]
        a = np.einsum("wab,wb->wa", Pt0, p)
        a[:, i] += 1.0 / z1
        c0 = np.zeros(z1.size)
        x = np.zeros(z1.size, dtype=complex)
        y = np.zeros(z1.size)
        sources = [(lc.Kr, Fr, -1.0)] + ([] if Fv is None else [(lc.Ky, Fv, 1.0)])
        eye = np.eye(P0.shape[-2])
        for K, F, sign in sources:
            B0 = (eye + sign * (PM0 @ K)) * F[:, None, :]
            U0 = (M0 @ K) * F[:, None, :]
            c = np.einsum("wa,wak->wk", qrow, K) * F
            c0 += np.einsum("wik,i->w", np.abs(B0) ** 2, lc.q)
            c0 += np.einsum("wik,i->w", np.abs(U0) ** 2, lc.r)
            x += sign * np.einsum("wik,i,wi,wk->w", B0.conj(), lc.q, a, c)
            x += np.einsum("wik,i,wi,wk->w", U0.conj(), lc.r, p, c)
            y += (np.abs(a) ** 2 @ lc.q + np.abs(p) ** 2 @ lc.r) * np.sum(np.abs(c) ** 2, -1)
        return cls(lc.w, P0[:, i, j].copy(), p[:, j], c0, x, y)

    def __call__(self, responses: np.ndarray) -> np.ndarray:
        """J per sample with the channel's response ``responses`` (..., n_w)."""
        d = responses - self.p0
        beta = d / (1.0 - d * self.g)
        dens = self.c0 + 2.0 * np.real(beta * self.x) + np.abs(beta) ** 2 * self.y
        return _integrate(dens, self.w)


def spectral_radius(lc: LinearController, G) -> float:
    """Largest eigenvalue magnitude of ``lc``'s loop on the plant ``G``.

    The plant x⁺ = A_p x + B_p u_k, y = C_p x, with u_k the controller's second state block
    after its update (``u_k = ξ_{k+1}[u]``), closes as
    [[A_p + B_p E B_y C_p, B_p E A_K], [B_y C_p, A_K]].
    """
    ss = G.realize(lc.model.sample_time)
    ny, nu = ss.C.shape[0], ss.B.shape[1]
    nK = lc.A_K.shape[0]
    By = lc.B_K[:, :ny]
    E = np.zeros((nu, nK))
    E[:, nK - nu :] = np.eye(nu)
    BE = ss.B @ E
    A = np.block([[ss.A + BE @ By @ ss.C, BE @ lc.A_K], [By @ ss.C, lc.A_K]])
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def _part(T_y, T_du, F, q, r, eye, sign):
    """Cost density of one exogenous input shaped by F: e = (I + sign·T_y)·F w for the
    set-points (sign −1: e = (I − P̃MK_r) r) and −(I + T_y) F w for disturbances."""
    Te = (eye + sign * T_y) * F[:, None, :]
    Tu = T_du * F[:, None, :]
    return np.einsum("...wij,i->...w", np.abs(Te) ** 2, q) + np.einsum(
        "...wij,i->...w", np.abs(Tu) ** 2, r
    )


def _integrate(c: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(1/π) ∫ c dω by the trapezoid rule on the grid (the part below its first point is
    negligible where c stays finite there, as it does for a loop with integral action)."""
    return np.trapezoid(c, w, axis=-1) / math.pi
