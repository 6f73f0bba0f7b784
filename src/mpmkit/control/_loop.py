"""The closed-loop kernel: plant, internal model and QP folded into one product per step.

`MPC.solve` is the readable control step: free response p, linear term f, bounds, QP. Over a
whole run the same step can be fused with the plant: the loop state is s = [x_p, x̂, u_{k−1}],
and one matrix K maps z = [s_{k−1}, Δu_{k−1}] to [s_k, f_k (less its known part), y_k, the
moving parts of the input bounds, the soft-limit rows]. Each step is then one matrix-vector
product, two subtractions and a warm-started daqp solve on `MPC.solver`.
``tests/test_mpc.py`` checks that this equals `MPC.solve` step by step on a constrained run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from mpmkit.errors import SolverError
from mpmkit.models import StateSpace

if TYPE_CHECKING:
    from mpmkit.control._mpc import MPC

__all__ = ["ClosedLoop", "LoopResult"]

#: Steps whose known parts of the QP (`ClosedLoop._known_parts`) are computed at once: fixed,
#: so the progress cadence never changes the round-off.
_BLOCK = 2000


class _Workspace(NamedTuple):
    lo: np.ndarray
    hi: np.ndarray
    c_lo: np.ndarray
    c_hi: np.ndarray
    lo_mv: np.ndarray
    hi_mv: np.ndarray
    lo_y: np.ndarray
    hi_y: np.ndarray
    z: np.ndarray
    buf: np.ndarray
    du: np.ndarray
    y: np.ndarray


@dataclass(frozen=True)
class LoopResult:
    """Moves Δu_k (n, nu) and noise-free plant outputs y_k − v_k (n, ny), deviation variables;
    ``soft_steps``: steps at which daqp reported a soft CV limit violated.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.control import MPC, MPCTuning
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> loop = MPC(model, MPCTuning(horizon=40)).closed_loop(model.G.realize(model.sample_time))
    >>> result = loop.run(np.tile([1.0, 0.0], (30, 1)), np.zeros((30, 2)))
    >>> result.y.shape, result.soft_steps
    ((30, 2), 0)
    """

    du: np.ndarray
    y: np.ndarray
    soft_steps: int


class ClosedLoop:
    """``mpc`` controlling the discrete plant ``plant`` (same inputs and outputs).

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.control import MPC, MPCTuning
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> loop = MPC(model, MPCTuning(horizon=40)).closed_loop(model.G.realize(model.sample_time))
    >>> r = np.tile([1.0, 0.0], (30, 1))  # XD set-point 1 mol % up, deviation variables
    >>> loop.run(r, np.zeros((30, 2))).y[-1].round(3)
    array([0.997, 0.   ])
    """

    def __init__(self, mpc: MPC, plant: StateSpace) -> None:
        self.mpc, self.plant = mpc, plant
        ssm, ny, nu = mpc.ss, mpc.ny, mpc.nu
        npx, nmx = plant.n_states, ssm.n_states
        ns = npx + nmx + nu
        Px, Pu, Pd = np.split(mpc.P, [nmx, nmx + nu], axis=1)
        # p = Px x̂ + Pu u_prev + Pd (C_p x_p + v − C x̂) = P_s s + Pd v
        P_s = np.hstack([Pd @ plant.C, Px - Pd @ ssm.C, Pu])
        n_du = mpc.Fp.shape[0]
        nc = n_du // nu
        tile_u = np.hstack([np.zeros((n_du, npx + nmx)), np.tile(np.eye(nu), (nc, 1))])
        rows = [mpc.Fp @ P_s, np.hstack([plant.C, np.zeros((ny, nmx + nu))]), tile_u]
        if mpc.tuning.soft_constraints:
            rows.append(P_s * mpc.output_scale[:, None])
        M = np.vstack(rows)
        A_s = np.zeros((ns, ns))
        A_s[:npx, :npx] = plant.A
        A_s[npx : npx + nmx, npx : npx + nmx] = ssm.A
        A_s[:npx, npx + nmx :] = plant.B
        A_s[npx : npx + nmx, npx + nmx :] = ssm.B
        A_s[npx + nmx :, npx + nmx :] = np.eye(nu)
        B_s = np.vstack([plant.B, ssm.B, np.eye(nu)])
        # One product per step: z = [s_{k-1}, Δu_{k-1}] ↦ [s_k, M s_k].
        AB = np.hstack([A_s, B_s])
        self.K = np.vstack([AB, M @ AB])
        self.Pd = Pd
        self.ns, self.n_du = ns, n_du

    def _workspace(self, n: int):
        """What a run of ``n`` steps writes into: the bounds (`MPC.bounds` at u_prev = 0,
        p = 0, rate bounds first) with their constant parts and the views the steps move,
        the loop vector z, the product buffer and the result arrays."""
        mpc = self.mpc
        c_lo, c_hi = mpc.bounds(np.zeros(mpc.nu), np.zeros(mpc.Fp.shape[1]))
        n_rate = 0 if mpc.rate_bounds is None else mpc.rate_bounds.size
        lo, hi = c_lo.copy(), c_hi.copy()
        soft = n_rate + self.n_du
        return _Workspace(
            lo, hi, c_lo[n_rate:], c_hi[n_rate:], lo[n_rate:], hi[n_rate:], lo[soft:],
            hi[soft:], np.zeros(self.ns + mpc.nu), np.empty(self.K.shape[0]),
            np.empty((n, mpc.nu)), np.empty((n, mpc.ny)),
        )  # fmt: skip

    def _solve(self, k: int, f: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        """daqp's move sequence and exit flag at step ``k``; `SolverError` if it failed."""
        self.mpc.solver.update(f=f, bupper=hi, blower=lo)
        x, _, flag, _ = self.mpc.solver.solve()
        if flag <= 0:
            m = self.mpc.model
            raise SolverError(
                f"daqp failed at step {k} (t = {k * m.sample_time:.4f} {m.time_unit}): "
                f"exit flag {flag}"
            )
        return x, flag

    def run(
        self,
        r: np.ndarray,
        v: np.ndarray,
        progress: Callable[[int], None] | None = None,
        chunk: int = 2000,
    ) -> LoopResult:
        """Run n = len(r) steps from rest for set-points ``r`` and output noise ``v`` (n, ny),
        both deviation variables; ``progress(k)`` is called every ``chunk`` steps."""
        mpc, ns, n_du = self.mpc, self.ns, self.n_du
        ny, nu = mpc.ny, mpc.nu
        n = r.shape[0]
        soft = mpc.tuning.soft_constraints
        moving_v = soft and bool(np.any(v))  # the soft CV bounds move with the noise
        ws = self._workspace(n)
        lo, hi, c_lo, c_hi, lo_mv, hi_mv, lo_y, hi_y = ws[:8]
        z, buf, DU, Y = ws.z, ws.buf, ws.du, ws.y
        K = self.K
        i_f = slice(ns, ns + n_du)
        i_y = slice(ns + n_du, ns + n_du + ny)
        i_w = slice(ns + n_du + ny, None)
        n_soft = 0
        for k in range(n):
            j = k % _BLOCK
            if j == 0:  # the noise's and set-points' known parts, a block at a time
                g, pvs = self._known_parts(r, v, k, k + _BLOCK, soft)
            np.dot(K, z, out=buf)
            z[:ns] = buf[:ns]
            Y[k] = buf[i_y]
            w = buf[i_w]
            np.subtract(c_lo, w, out=lo_mv)
            np.subtract(c_hi, w, out=hi_mv)
            if moving_v:
                lo_y -= pvs[j]
                hi_y -= pvs[j]
            f = buf[i_f]
            f += g[j]
            x, flag = self._solve(k, f, lo, hi)
            if flag == 2:
                n_soft += 1
            DU[k] = z[ns:] = x[:nu]
            if progress is not None and k % chunk == chunk - 1:
                progress(k + 1)
        return LoopResult(du=DU, y=Y, soft_steps=n_soft)

    def _known_parts(self, r: np.ndarray, v: np.ndarray, a: int, b: int, soft: bool):
        """For steps a … b − 1: the known part of f (Fp Pd v_k − Fr r_k) and the soft rows'
        share of p (the measurement part Pd v_k, scaled). Computed a block at a time: the
        whole run's would hold (horizon × n_CV + n_moves) floats a step (4 GB for a year
        of 10-s samples)."""
        mpc = self.mpc
        pv = v[a:b] @ self.Pd.T
        g = pv @ mpc.Fp.T - r[a:b] @ mpc.Fr.T
        return g, (pv * mpc.output_scale if soft else None)

    def run_plant(
        self,
        r: np.ndarray,
        measure: Callable[[np.ndarray], np.ndarray],
        v: np.ndarray,
        progress: Callable[[int], None] | None = None,
        chunk: int = 2000,
    ) -> LoopResult:
        """Run len(r) steps on a plant outside the loop (this loop built on a plant with no
        states, `MPC.external_loop`): ``measure(u)`` holds the deviation inputs u_{k−1} for
        one sample and returns the plant's deviation outputs y_k, to which the noise
        ``v[k]`` is added. ``LoopResult.y`` holds the plant's outputs without the noise."""
        mpc, ns, n_du = self.mpc, self.ns, self.n_du
        ny, nu = mpc.ny, mpc.nu
        if ns != mpc.ss.n_states + nu:
            raise ValueError("run_plant needs a loop on an external plant (MPC.external_loop)")
        n = r.shape[0]
        Pd, Fp, Fr = self.Pd, mpc.Fp, mpc.Fr
        scale = mpc.output_scale if mpc.tuning.soft_constraints else None
        ws = self._workspace(n)
        lo, hi, c_lo, c_hi, lo_mv, hi_mv, lo_y, hi_y = ws[:8]
        z, buf, DU, Y = ws.z, ws.buf, ws.du, ws.y
        K = self.K
        i_f = slice(ns, ns + n_du)
        i_w = slice(ns + n_du + ny, None)
        i_u = slice(ns - nu, ns)
        n_soft = 0
        for k in range(n):
            np.dot(K, z, out=buf)
            z[:ns] = buf[:ns]
            y = measure(z[i_u])
            Y[k] = y
            pv = Pd @ (y + v[k])
            w = buf[i_w]
            np.subtract(c_lo, w, out=lo_mv)
            np.subtract(c_hi, w, out=hi_mv)
            if scale is not None:
                pvs = pv * scale
                lo_y -= pvs
                hi_y -= pvs
            f = buf[i_f] + Fp @ pv - Fr @ r[k]
            x, flag = self._solve(k, f, lo, hi)
            n_soft += flag == 2
            DU[k] = z[ns:] = x[:nu]
            if progress is not None and k % chunk == chunk - 1:
                progress(k + 1)
        return LoopResult(du=DU, y=Y, soft_steps=n_soft)
