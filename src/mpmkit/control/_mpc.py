"""Constrained linear MPC in internal-model form (paper eq. 1, Fig. 2).

The condensed QP over the move sequence ΔU = (Δu_k, …, Δu_{k+Nc−1}) is built once:

    min ½ ΔUᵀ H ΔU + fᵀ ΔU,   H = 2(ΘᵀQ̄Θ + R̄),   f = 2ΘᵀQ̄ (p − E r)

where p = Φ x̂_k + S̄ u_{k−1} + E d̂ is the predicted free response over N_P samples with
the constant output-disturbance correction d̂ = y − ŷ of the internal model. Per step only
f and the bounds change; daqp keeps its workspace and warm-starts from the last active set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import daqp
import numpy as np

from mpmkit.control._loop import ClosedLoop
from mpmkit.errors import ModelError, SettingsError, SolverError
from mpmkit.limits import MAX_CONTROL_HORIZON, MAX_HORIZON
from mpmkit.models import ProcessModel, StateSpace

__all__ = ["MPC", "MPCTuning", "QPSolution"]

_SOFT = 8  # daqp sense flag: soft constraint
_EXIT_MEANING = {
    1: "optimal",
    2: "optimal with soft constraints violated",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "non-convex problem",
    -6: "initial working set overdetermined",
}


@dataclass(frozen=True)
class MPCTuning:
    """MPC settings. Weights are relative: Q_i = q_i / range_i², R_j = r_j / range_j².

    Parameters
    ----------
    horizon : int
        Prediction horizon N_P in samples (paper: 20).
    control_horizon : int
        Control horizon N_C in samples (paper: 5).
    q : tuple of float or None
        Per-CV tracking weights before range scaling (default all 1).
    r : tuple of float or None
        Per-MV move weights before range scaling (default all 0.1).
    rate_limits : tuple of float or None
        Largest |Δu| per sample for each MV, engineering units; None for no rate bounds.
    soft_constraints : bool
        Keep the CV limits as soft constraints over the horizon.

    Examples
    --------
    >>> tuning = MPCTuning(horizon=40, r=(1.0, 1.0))
    >>> tuning.horizon, tuning.control_horizon, tuning.soft_constraints
    (40, 5, True)
    """

    horizon: int = 20
    control_horizon: int = 5
    q: tuple[float, ...] | None = None
    r: tuple[float, ...] | None = None
    rate_limits: tuple[float, ...] | None = None
    soft_constraints: bool = True

    def __post_init__(self) -> None:
        for key, top in (("horizon", MAX_HORIZON), ("control_horizon", MAX_CONTROL_HORIZON)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 1 <= v <= top:
                raise SettingsError(
                    f"{key}={v!r} must be a whole number of samples from 1 to {top:,}",
                    parameter=key,
                )
        if self.control_horizon > self.horizon:
            raise SettingsError(
                f"control_horizon={self.control_horizon} exceeds horizon={self.horizon}",
                parameter="control_horizon",
            )
        for key in ("q", "r", "rate_limits"):
            v = getattr(self, key)
            if v is None:
                continue
            if isinstance(v, str | bytes) or not isinstance(v, tuple | list | np.ndarray):
                raise SettingsError(
                    f"{key}={v!r} must be a list of numbers, one per "
                    f"{'CV' if key == 'q' else 'MV'}",
                    parameter=key,
                )
            bad = [
                x
                for x in v
                if isinstance(x, bool)
                or not isinstance(x, int | float | np.floating | np.integer)
                or not math.isfinite(x)
                or x < 0
                or (key != "q" and x == 0)
            ]
            if bad:
                need = ">= 0" if key == "q" else "> 0"
                raise SettingsError(
                    f"{key}: {bad[0]!r} is not a finite number {need}", parameter=key
                )
        if not isinstance(self.soft_constraints, bool | np.bool_):
            raise SettingsError(
                f"soft_constraints={self.soft_constraints!r} must be true or false",
                parameter="soft_constraints",
            )

    def weights(self, model: ProcessModel) -> tuple[np.ndarray, np.ndarray]:
        """Diagonals of Q (per CV) and R (per MV), scaled by the variables' ranges."""
        ny, nu = len(model.outputs), len(model.inputs)
        q = np.ones(ny) if self.q is None else np.asarray(self.q, dtype=float)
        r = np.full(nu, 0.1) if self.r is None else np.asarray(self.r, dtype=float)
        for key, w, n, what in (("q", q, ny, "CV"), ("r", r, nu, "MV")):
            if w.shape != (n,):
                raise SettingsError(
                    f"{key} has {w.size} value(s); model {model.name} has {n} {what}s",
                    parameter=key,
                )
        if (
            np.any(q < 0)
            or np.any(r <= 0)
            or not (np.all(np.isfinite(q)) and np.all(np.isfinite(r)))
        ):
            raise SettingsError("q must be >= 0 and r > 0, all finite")
        ranges_y = np.array([v.range for v in model.outputs])
        ranges_u = np.array([v.range for v in model.inputs])
        return q / ranges_y**2, r / ranges_u**2

    def rate_bounds(self, model: ProcessModel) -> np.ndarray | None:
        """The largest |Δu| per sample of each MV (engineering units), or None."""
        if self.rate_limits is None:
            return None
        rl = np.asarray(self.rate_limits, dtype=float)
        nu = len(model.inputs)
        if rl.shape != (nu,):
            raise SettingsError(
                f"rate_limits has {rl.size} value(s); model {model.name} has {nu} MVs",
                parameter="rate_limits",
            )
        return rl

    @classmethod
    def from_dict(
        cls, d: dict, where: str = "tuning", lines: dict[str, int] | None = None
    ) -> MPCTuning:
        """Settings from `to_dict` or a model file's ``[mpc]`` table (lists become tuples);
        a wrong key or value raises `ModelError` prefixed with ``where`` (and, when
        ``lines`` maps the key at fault to its line, ``where:line``)."""
        try:
            return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
        except (TypeError, ValueError) as exc:
            line = (lines or {}).get(getattr(exc, "parameter", None) or "")
            if line is not None and ": " in where:
                file, _, table = where.partition(": ")
                where = f"{file}:{line}: {table}"
            raise ModelError(f"{where}: {exc}") from None

    def to_dict(self) -> dict:
        return {
            "horizon": self.horizon,
            "control_horizon": self.control_horizon,
            "q": None if self.q is None else list(self.q),
            "r": None if self.r is None else list(self.r),
            "rate_limits": None if self.rate_limits is None else list(self.rate_limits),
            "soft_constraints": self.soft_constraints,
        }


@dataclass(frozen=True)
class QPSolution:
    """First move of the optimal sequence, the whole sequence and the solver's report.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import wood_berry
    >>> mpc = MPC(wood_berry(), MPCTuning(horizon=40))
    >>> sol = mpc.solve(np.zeros(mpc.nx), np.zeros(2), np.zeros(2), np.array([1.0, 0.0]))
    >>> sol.status, sol.du.shape, sol.dU.shape
    ('optimal', (2,), (10,))
    """

    du: np.ndarray
    dU: np.ndarray
    exitflag: int
    iterations: int

    @property
    def status(self) -> str:
        return _EXIT_MEANING.get(self.exitflag, f"exit flag {self.exitflag}")


@dataclass
class MPC:
    """Constrained MPC for ``model`` with ``tuning``; everything in deviation variables.

    The attributes below are built in the constructor and never changed.

    Attributes
    ----------
    H : ndarray, shape (nU, nU)
        Hessian of the condensed QP.
    Theta : ndarray, shape (N_P·ny, N_C·nu)
        Dynamic matrix of step-response coefficients.
    P : ndarray, shape (N_P·ny, nx + nu + ny)
        Map from (x̂, u_{k−1}, d̂) to the predicted free response p.
    output_scale : ndarray, shape (N_P·ny,)
        1/range scaling of the soft CV-limit rows.
    rate_bounds : ndarray, shape (N_C·nu,), or None
        Largest |Δu| per move.
    solver : object
        The daqp workspace, set up once and warm-started by every solve.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import wood_berry
    >>> mpc = MPC(wood_berry(), MPCTuning(horizon=40))
    >>> mpc.H.shape  # N_C × n_MV moves
    (10, 10)
    >>> sol = mpc.solve(np.zeros(mpc.nx), np.zeros(2), np.zeros(2), np.array([1.0, 0.0]))
    >>> sol.du.round(3)  # the first move towards XD 1 mol % above its operating point
    array([ 0.421, -0.02 ])
    """

    model: ProcessModel
    tuning: MPCTuning = field(default_factory=MPCTuning)

    def __post_init__(self) -> None:
        m, t = self.model, self.tuning
        ss = m.G.realize(m.sample_time)
        self.ss = ss
        ny, nu, nx = ss.C.shape[0], ss.B.shape[1], ss.n_states
        Np, Nc = t.horizon, t.control_horizon
        self.ny, self.nu, self.nx = ny, nu, nx
        # free-response and step-response coefficients
        Phi = np.empty((Np, ny, nx))
        S = np.zeros((Np + 1, ny, nu))  # S[j] = sum_{i<j} C A^i B
        CA = ss.C.copy()
        for j in range(1, Np + 1):
            S[j] = S[j - 1] + CA @ ss.B
            CA = CA @ ss.A
            Phi[j - 1] = CA
        Theta = np.zeros((Np * ny, Nc * nu))
        for j in range(1, Np + 1):
            for lag in range(min(j, Nc)):
                Theta[(j - 1) * ny : j * ny, lag * nu : (lag + 1) * nu] = S[j - lag]
        E = np.tile(np.eye(ny), (Np, 1))
        self.Theta = Theta
        self.P = np.hstack([Phi.reshape(Np * ny, nx), S[1:].reshape(Np * ny, nu), E])
        qd, rd = t.weights(m)
        Qbar = np.tile(qd, Np)
        Rbar = np.tile(rd, Nc)
        self.H = 2.0 * (Theta.T @ (Qbar[:, None] * Theta) + np.diag(Rbar))
        self.Fp = 2.0 * Theta.T * Qbar  # f = Fp @ (p - E r)
        self.Fr = self.Fp @ E  # so f = Fp @ p - Fr @ r
        # constraints: [rate bounds (simple)] + input bounds + soft CV limits
        self.u_low = np.array([v.low for v in m.inputs]) - m.u_op
        self.u_high = np.array([v.high for v in m.inputs]) - m.u_op
        self.y_low = np.array([v.low for v in m.outputs]) - m.y_op
        self.y_high = np.array([v.high for v in m.outputs]) - m.y_op
        Lam = np.kron(np.tril(np.ones((Nc, Nc))), np.eye(nu))
        blocks = [Lam]
        scale_y = 1.0 / np.tile([v.range for v in m.outputs], Np)
        if t.soft_constraints:
            blocks.append(Theta * scale_y[:, None])
        self.A_con = np.vstack(blocks)
        self.output_scale = scale_y
        rl = t.rate_bounds(m)
        self.rate_bounds = None if rl is None else np.tile(rl, Nc)
        n_simple = 0 if self.rate_bounds is None else Nc * nu
        n_rows = self.A_con.shape[0]
        self.sense = np.zeros(n_simple + n_rows, dtype=np.int32)
        if t.soft_constraints:
            self.sense[n_simple + Nc * nu :] = _SOFT
        self._n_simple = n_simple
        self._Nc = Nc
        self.solver = daqp.Model()
        lo, hi = self.bounds(np.zeros(nu), np.zeros(Np * ny))
        flag, _ = self.solver.setup(self.H, np.zeros(Nc * nu), self.A_con, hi, lo, self.sense)
        if flag < 0:
            raise SolverError(f"daqp setup failed with exit flag {flag}")

    # -- the pieces of one step -----------------------------------------------------------
    def free_response(
        self, x_hat: np.ndarray, u_prev: np.ndarray, d_hat: np.ndarray
    ) -> np.ndarray:
        """Predicted outputs over the horizon with inputs held at u_{k−1}: p (N_P·ny,)."""
        return self.P @ np.concatenate([x_hat, u_prev, d_hat])

    def linear_term(self, p: np.ndarray, r: np.ndarray) -> np.ndarray:
        """f = 2ΘᵀQ̄(p − E r) for set-point ``r`` held over the horizon."""
        return self.Fp @ p - self.Fr @ r

    def bounds(self, u_prev: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds (simple bounds first, then the rows of ``A_con``)."""
        lo = [np.tile(self.u_low - u_prev, self._Nc)]
        hi = [np.tile(self.u_high - u_prev, self._Nc)]
        if self.tuning.soft_constraints:
            n = p.size // self.ny
            lo.append((np.tile(self.y_low, n) - p) * self.output_scale)
            hi.append((np.tile(self.y_high, n) - p) * self.output_scale)
        if self.rate_bounds is not None:
            lo.insert(0, -self.rate_bounds)
            hi.insert(0, self.rate_bounds)
        return np.concatenate(lo), np.concatenate(hi)

    def unconstrained(self, f: np.ndarray) -> np.ndarray:
        """Analytic least-squares move sequence ΔU = −H⁻¹ f (no constraint active)."""
        return -np.linalg.solve(self.H, f)

    def closed_loop(self, plant: StateSpace) -> ClosedLoop:
        """This controller on the discrete ``plant``, fused into one product per step (the
        fast form of calling `solve` every step; `ClosedLoop.run` runs it)."""
        return ClosedLoop(self, plant)

    def external_loop(self) -> ClosedLoop:
        """This controller on a plant simulated outside the loop (a nonlinear plant):
        `ClosedLoop.run_plant` asks the plant for each sample's outputs."""
        ny, nu = self.ny, self.nu
        none = StateSpace(
            A=np.zeros((0, 0)),
            B=np.zeros((0, nu)),
            C=np.zeros((ny, 0)),
            C_channel=np.zeros((ny, nu, 0)),
            ts=self.model.sample_time,
        )
        return ClosedLoop(self, none)

    def solve(
        self,
        x_hat: np.ndarray,
        u_prev: np.ndarray,
        d_hat: np.ndarray,
        r: np.ndarray,
        step: int = -1,
    ) -> QPSolution:
        """Solve the QP for one control step; raise `SolverError` if daqp fails."""
        p = self.free_response(x_hat, u_prev, d_hat)
        f = self.linear_term(p, r)
        lo, hi = self.bounds(u_prev, p)
        return self.solve_qp(f, lo, hi, step)

    def solve_qp(
        self, f: np.ndarray, lo: np.ndarray, hi: np.ndarray, step: int = -1
    ) -> QPSolution:
        """Update daqp's warm workspace with ``f`` and bounds, and solve."""
        self.solver.update(f=f, bupper=hi, blower=lo)
        x, _, flag, info = self.solver.solve()
        if flag <= 0:
            raise SolverError(
                f"daqp failed at control step {step}: {_EXIT_MEANING.get(flag, flag)} "
                f"(exit flag {flag})"
            )
        return QPSolution(
            du=x[: self.nu], dU=x, exitflag=int(flag), iterations=int(info["iterations"])
        )
