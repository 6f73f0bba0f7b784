"""Constrained MPC: the QP solution against least squares, bounds that must hold."""

import numpy as np
import pytest

from mpmkit.control import MPC, MPCTuning
from mpmkit.errors import SolverError


def lstsq_moves(mpc, p, r):
    """Minimise Σ‖Q^½(ΘΔU + p − Er)‖² + ‖R^½ΔU‖² by stacked least squares (no H, no f)."""
    qd, rd = mpc.tuning.weights(mpc.model)
    Np, Nc = mpc.tuning.horizon, mpc.tuning.control_horizon
    sq = np.sqrt(np.tile(qd, Np))
    sr = np.sqrt(np.tile(rd, Nc))
    A = np.vstack([sq[:, None] * mpc.Theta, np.diag(sr)])
    b = np.concatenate([-sq * (p - np.tile(r, Np)), np.zeros(Nc * mpc.nu)])
    return np.linalg.lstsq(A, b, rcond=None)[0]


def test_unconstrained_move_equals_least_squares(mill):
    mpc = MPC(mill)
    rng = np.random.default_rng(0)
    x_hat = rng.standard_normal(mpc.nx) * 1e-3
    u_prev = np.array([5.0, -2.0, 3.0])
    d_hat = np.array([1e-3, -5e-4, 0.05])
    r = np.array([0.002, 0.001, 0.1])
    p = mpc.free_response(x_hat, u_prev, d_hat)
    ref = lstsq_moves(mpc, p, r)
    sol = mpc.solve(x_hat, u_prev, d_hat, r)
    assert sol.exitflag == 1
    # one well-conditioned least-squares problem (cond 94) solved three ways: measured
    # 1e-13 of the largest move, 4e-11 relative on the smallest entries, under other BLAS
    # kernels too; daqp (1e-6 relative, 1e-9 of the largest move) and the direct solve (1e-8)
    # keep a margin of 100 and more
    np.testing.assert_allclose(sol.dU, ref, rtol=1e-6, atol=1e-9 * np.abs(ref).max())
    np.testing.assert_allclose(mpc.unconstrained(mpc.linear_term(p, r)), ref, rtol=1e-8)


def test_input_bounds_bind_when_the_unconstrained_move_exceeds_them(mill):
    mpc = MPC(mill)
    z = np.zeros(mpc.nx)
    r = np.array([0.0, 0.05, 0.0])  # JT +5 %: least squares asks for far more MFO than 200 t/h
    p = mpc.free_response(z, np.zeros(3), np.zeros(3))
    free = lstsq_moves(mpc, p, r)
    u_free = np.cumsum(free.reshape(-1, 3), axis=0)
    assert np.any(u_free > mpc.u_high + 1) or np.any(u_free < mpc.u_low - 1)
    sol = mpc.solve(z, np.zeros(3), np.zeros(3), r)
    u = np.cumsum(sol.dU.reshape(-1, 3), axis=0)
    # hard bounds: daqp's primal_tol (1e-6; the QP's MV rows are in engineering units)
    assert np.all(u <= mpc.u_high + 1e-6) and np.all(u >= mpc.u_low - 1e-6)


def test_rate_bounds_hold(mill):
    mpc = MPC(mill, MPCTuning(rate_limits=(5.0, 2.0, 5.0)))
    sol = mpc.solve(np.zeros(mpc.nx), np.zeros(3), np.zeros(3), np.array([0.0, 0.05, 0.0]))
    # hard rate bounds: daqp's primal_tol, 1e-6
    assert np.all(np.abs(sol.dU.reshape(-1, 3)) <= np.array([5.0, 2.0, 5.0]) + 1e-6)


def test_solver_failure_is_reported(mill):
    mpc = MPC(mill)
    mpc.solver.settings = {"iter_limit": 1}
    with pytest.raises(SolverError, match="exit flag"):
        mpc.solve(np.zeros(mpc.nx), np.zeros(3), np.zeros(3), np.array([0.0, 0.05, 0.0]))


def test_weights_scale_with_ranges(mill):
    q, r = MPCTuning().weights(mill)
    # a division each: round-off (assert_allclose's default rtol 1e-7)
    np.testing.assert_allclose(q, 1 / np.array([0.3, 0.2, 7.5]) ** 2)
    np.testing.assert_allclose(r, 0.1 / np.array([800.0, 200.0, 400.0]) ** 2)


def step_by_step(mpc, plant, r, v):
    """The readable loop: measure, correct, `MPC.solve`, advance plant and model."""
    ssm = mpc.ss
    xp, xm, u = np.zeros(plant.n_states), np.zeros(ssm.n_states), np.zeros(mpc.nu)
    du_all, y_all = [], []
    for k in range(r.shape[0]):
        y = plant.C @ xp
        d_hat = y + v[k] - ssm.C @ xm
        du = mpc.solve(xm, u, d_hat, r[k], k).du
        u = u + du
        du_all.append(du)
        y_all.append(y)
        xp = plant.A @ xp + plant.B @ u
        xm = ssm.A @ xm + ssm.B @ u
    return np.array(du_all), np.array(y_all)


@pytest.mark.parametrize(
    "tuning",
    [MPCTuning(), MPCTuning(rate_limits=(20.0, 5.0, 10.0)), MPCTuning(soft_constraints=False)],
    ids=["default", "rate-limits", "hard-outputs"],
)
def test_fused_closed_loop_equals_solve_step_by_step(mill, tuning):
    """`MPC.closed_loop` (one product per step) is `MPC.solve` in a loop, on a run whose
    JT step drives MFO to its upper bound, with noise and a disturbance in the measurement."""
    from mpmkit.simulation import Excitation, load_scenario

    plant = load_scenario("paper").plant(mill).G.realize(mill.sample_time)
    n = 900  # 2.5 h: the step at 1 h saturates MFO
    r = Excitation.step(at=1.0).setpoints(mill, n, np.random.default_rng(0)) - mill.y_op
    rng = np.random.default_rng(1)
    v = rng.standard_normal((n, 3)) * np.array([2e-4, 2e-4, 0.02])
    v[n // 2 :, 0] += 0.005
    fused = MPC(mill, tuning).closed_loop(plant).run(r, v)
    du, y = step_by_step(MPC(mill, tuning), plant, r, v)
    u = np.cumsum(du, axis=0) + mill.u_op
    # on the bound / rate limit to daqp's primal_tol, 1e-6 (engineering units)
    if tuning.rate_limits is None:  # MFO at its bound
        assert u[:, 1].max() == pytest.approx(mill.inputs[1].high, abs=1e-6)
    else:  # MFO at its rate limit
        assert np.abs(du[:, 1]).max() == pytest.approx(tuning.rate_limits[1], abs=1e-6)
    # moves as fractions of each MV's range (CFF spans 800 m³/h): warm-started daqp on two
    # workspaces differs in the last digits only (round-off of moves of O(100): 1e-13 of
    # the range; 1e-10 with margin, as for y of O(1))
    ranges = np.array([v.range for v in mill.inputs])
    np.testing.assert_allclose(fused.du / ranges, du / ranges, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fused.y, y, rtol=0, atol=1e-10)
