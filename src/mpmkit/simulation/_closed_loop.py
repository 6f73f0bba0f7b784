"""Closed-loop simulation: plant (model with mismatch) under the model's constrained MPC.

One control step k, all in deviation variables (paper Fig. 2):

1. measure y_k = C_p x_k + v_k (v: measurement noise plus unmeasured disturbances);
2. internal-model correction d̂_k = y_k − C x̂_k;
3. solve the QP for ΔU with set-point r_k held over the horizon; u_k = u_{k−1} + Δu_k;
4. advance the plant and the controller's model with the same u_k.

The record keeps what a historian would: time, u_k, y_k and r_k in engineering units.
"""

from __future__ import annotations

import sys
import time as _time
from collections.abc import Sequence
from importlib.metadata import version

import numpy as np
from tqdm import tqdm

from mpmkit.control import MPC, MPCTuning
from mpmkit.data import Record
from mpmkit.errors import ScenarioError, SolverError
from mpmkit.models import ProcessModel, mill
from mpmkit.simulation._excitation import Disturbance, Excitation
from mpmkit.simulation._scenario import Scenario, load_scenario

__all__ = ["DEFAULT_HOURS", "DEFAULT_SAMPLES", "simulate"]

#: Default run length per excitation, in samples: 60 h of dither and 10 h around the step
#: for the mill (see the accuracy-vs-length study in the README).
DEFAULT_SAMPLES = {"dither": 21600, "step": 3600, "prbs": 21600}
#: The same for the mill's 10 s sample time, in hours.
DEFAULT_HOURS = {k: v * 10.0 / 3600.0 for k, v in DEFAULT_SAMPLES.items()}

_PROGRESS_CHUNK = 2000


def simulate(
    model: ProcessModel | None = None,
    scenario: Scenario | str = "paper",
    excitation: Excitation | str = "dither",
    hours: float | None = None,
    seed: int = 0,
    noise: dict[str, float] | None = None,
    disturbances: Sequence[Disturbance] = (),
    tuning: MPCTuning | None = None,
    progress: bool = False,
) -> Record:
    """Simulate the plant under MPC and return what a historian would record.

    Parameters
    ----------
    model : ProcessModel, optional
        The controller's model (default: the grinding mill, paper eq. 2).
    scenario : Scenario or str
        Plant = model with this mismatch (``"paper"``: SPEC §3, ``"none"``, or a TOML path).
    excitation : Excitation or {"dither", "step", "prbs"}
        Set-point profile (SPEC §4).
    hours : float, optional
        Run length in the model's time unit (default `DEFAULT_SAMPLES` of the excitation).
    seed : int
        Seed of every random stream (dither, PRBS, measurement noise).
    noise : dict, optional
        Measurement-noise standard deviation per CV, model units.
    disturbances : sequence of Disturbance
        Unmeasured output disturbances (steps, drifts).
    tuning : MPCTuning, optional
        Controller settings (default `MPCTuning()`).
    progress : bool
        Show a progress bar on standard error.
    """
    model = model or mill()
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    if isinstance(excitation, str):
        excitation = Excitation(kind=excitation) if excitation != "step" else Excitation.step()
    tuning = tuning or MPCTuning()
    ts = model.sample_time
    hours = DEFAULT_SAMPLES[excitation.kind] * ts if hours is None else float(hours)
    n = round(hours / ts)
    if n < 2:
        raise ScenarioError(f"hours={hours} gives {n} samples; need at least 2")
    noise = dict(noise or {})
    for cv, s in noise.items():
        model.output_index(cv)
        if not (np.isfinite(s) and s >= 0):
            raise ScenarioError(f"noise for {cv}={s!r} must be finite and >= 0")
    for d in disturbances:
        model.output_index(d.cv)

    plant = scenario.plant(model)
    mpc = MPC(model, tuning)
    ssp = plant.G.realize(ts)
    ssm = mpc.ss
    ny, nu = mpc.ny, mpc.nu
    seq = np.random.SeedSequence(seed)
    rng_sp, rng_noise = (np.random.default_rng(s) for s in seq.spawn(2))
    t = np.arange(n) * ts
    r = excitation.setpoints(model, n, rng_sp) - model.y_op
    v = rng_noise.standard_normal((n, ny)) * np.array(
        [noise.get(c, 0.0) for c in model.output_names]
    )
    for d in disturbances:
        v[:, model.output_index(d.cv)] += d.signal(t)

    # Fold plant, model and the QP into one matrix built once. The loop state is
    # s = [x_p, x̂, u_prev]; M @ s gives f (less its per-step known part), the plant output
    # and the parts of the bounds that move; s⁺ = A_s s + B_s Δu.
    npx, nmx = ssp.n_states, ssm.n_states
    ns = npx + nmx + nu
    Px, Pu, Pd = np.split(mpc.P, [nmx, nmx + nu], axis=1)
    # p = Px x̂ + Pu u_prev + Pd (C_p x_p + v − C x̂) = P_s s + Pd v
    P_s = np.hstack([Pd @ ssp.C, Px - Pd @ ssm.C, Pu])
    Nc, Np = tuning.control_horizon, tuning.horizon
    n_du = Nc * nu
    tile_u = np.hstack([np.zeros((n_du, npx + nmx)), np.tile(np.eye(nu), (Nc, 1))])
    rows = [mpc.Fp @ P_s, np.hstack([ssp.C, np.zeros((ny, nmx + nu))]), tile_u]
    pv = v @ Pd.T  # measurement part of p, all steps at once
    moving_v = False
    if tuning.soft_constraints:
        rows.append(P_s * mpc.output_scale[:, None])
        pvs = pv * mpc.output_scale
        moving_v = bool(np.any(pvs))
    M = np.vstack(rows)
    g = pv @ mpc.Fp.T - r @ mpc.Fr.T  # per-step known part of f
    # constant parts of the bounds: MPC.bounds at u_prev = 0, p = 0 (rate bounds first)
    c_lo, c_hi = mpc.bounds(np.zeros(nu), np.zeros(Np * ny))
    n_rate = 0 if mpc.rate_bounds is None else mpc.rate_bounds.size
    lo, hi = c_lo.copy(), c_hi.copy()
    c_lo, c_hi = c_lo[n_rate:], c_hi[n_rate:]
    lo_mv, hi_mv = lo[n_rate:], hi[n_rate:]
    lo_y, hi_y = lo[n_rate + n_du :], hi[n_rate + n_du :]
    A_s = np.zeros((ns, ns))
    A_s[:npx, :npx] = ssp.A
    A_s[npx : npx + nmx, npx : npx + nmx] = ssm.A
    A_s[:npx, npx + nmx :] = ssp.B
    A_s[npx : npx + nmx, npx + nmx :] = ssm.B
    A_s[npx + nmx :, npx + nmx :] = np.eye(nu)
    B_s = np.vstack([ssp.B, ssm.B, np.eye(nu)])
    # One product per step: z = [s_{k-1}, Δu_{k-1}] ↦ [s_k, M s_k].
    AB = np.hstack([A_s, B_s])
    K = np.vstack([AB, M @ AB])
    solver = mpc.solver
    i_f = slice(ns, ns + n_du)
    i_y = slice(ns + n_du, ns + n_du + ny)
    i_w = slice(ns + n_du + ny, None)

    z = np.zeros(ns + nu)
    buf = np.empty(K.shape[0])
    DU = np.empty((n, nu))
    Y = np.empty((n, ny))
    n_soft = 0
    bar = tqdm(
        total=n, unit="step", desc="simulate", disable=not progress, file=sys.stderr, leave=False
    )
    wall = _time.perf_counter()
    for k in range(n):
        np.dot(K, z, out=buf)
        z[:ns] = buf[:ns]
        Y[k] = buf[i_y]
        w = buf[i_w]
        np.subtract(c_lo, w, out=lo_mv)
        np.subtract(c_hi, w, out=hi_mv)
        if moving_v:
            lo_y -= pvs[k]
            hi_y -= pvs[k]
        f = buf[i_f]
        f += g[k]
        solver.update(f=f, bupper=hi, blower=lo)
        x, _, flag, _ = solver.solve()
        if flag <= 0:
            raise SolverError(
                f"daqp failed at step {k} (t = {t[k]:.4f} {model.time_unit}): exit flag {flag}"
            )
        if flag == 2:
            n_soft += 1
        du = x[:nu]
        DU[k] = du
        z[ns:] = du
        if progress and k % _PROGRESS_CHUNK == _PROGRESS_CHUNK - 1:
            bar.update(_PROGRESS_CHUNK)
    bar.update(n - bar.n)
    bar.close()
    wall = _time.perf_counter() - wall
    U = np.cumsum(DU, axis=0)
    Y += v

    meta = {
        "generator": f"mpmkit {version('mpmkit')} simulate",
        "scenario": {
            "name": scenario.name,
            "channels": [c.__dict__ for c in scenario.channels],
        },
        "excitation": excitation.to_dict(model),
        "seed": seed,
        "hours": hours,
        "sample_time": ts,
        "noise": noise,
        "disturbances": [d.to_dict() for d in disturbances],
        "tuning": tuning.to_dict(),
        "soft_limit_steps": n_soft,
        "wall_seconds": round(wall, 3),
    }
    return Record(
        time=t,
        u=U + model.u_op,
        y=Y + model.y_op,
        r=r + model.y_op,
        model=model,
        meta=meta,
    )
