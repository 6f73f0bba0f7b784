"""Are the control-relevant tolerance edges right? Each edge against the MPC's own
constrained closed loop (daqp), not the linear analysis that found it.

Run:  .venv/bin/python benchmarks/relevance_edges.py [--models mill,wood-berry,lv]
                                                    [--holds 400] [--seed 1]

For every channel, parameter and side of `mpmkit tolerances --model M`:

- a ``loss`` edge: the plant with that one parameter at the edge and the model as plant are
  both run under the same random-step set-points (the table's profile: σ 5 % of each CV's
  range scaled to keep the nominal loop within its limits, mean hold five horizons;
  ``--holds`` holds long), and the measured rise of the MPC's cost must lie within ±20 % of
  the threshold (8–12 % for the default 10 %);
- an ``unstable`` edge: the same run just beyond the edge (×1.05, or 0.25 sample) must lose
  stability: over a run of six predicted e-folding times (from the loop's eigenvalues; at
  most 400,000 samples) the error envelope of its last tenth must exceed that of its
  second tenth e² times, or the cost rise by more than the threshold tenfold;
- a ``limit`` edge: the run at the search's end must cost less than 1.2 × the threshold.

Each check runs twice: at the table's own profile (where the mismatched loop may reach its
limits, and the linear analysis may be off), and with every set-point σ a tenth of that
(the linear regime: what the analysis itself claims). Prints one line per edge and the
counts of edges that hold, with the time taken.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from mpmkit.cases import model_spec, model_tuning
from mpmkit.control import MPC
from mpmkit.relevance import LinearController, OperatingProfile, control_tolerances
from mpmkit.relevance._channels import PARTS, changed, replace_element
from mpmkit.relevance._loop import spectral_radius

MODELS = {"mill": "mill", "wood-berry": "wood-berry", "lv": "benchmarks/plants/lv-column.toml"}


def setpoints(model, profile, n: int, rng) -> np.ndarray:
    """Random steps: each CV holds a level for a geometric time (mean ``hold``), then jumps
    to a new level from N(0, σ²) (`OperatingProfile`)."""
    std = np.array([profile.setpoint_std[k] for k in model.output_names])
    r = np.zeros((n, std.size))
    level = rng.normal(0.0, std)
    jumps = rng.random((n, std.size)) < 1.0 / profile.hold
    for k in range(n):
        level = np.where(jumps[k], rng.normal(0.0, std), level)
        r[k] = level
    return r


def run_cost(mpc, G, r) -> tuple[float, float]:
    """The MPC's cost per sample and the growth of the error envelope (last tenth of the run
    over its second tenth)."""
    res = mpc.closed_loop(G.realize(mpc.model.sample_time)).run(r, np.zeros_like(r))
    q, w = mpc.tuning.weights(mpc.model)
    e = r - res.y
    if not np.all(np.isfinite(e)):
        return math.inf, math.inf
    cost = float(np.mean(e**2 @ q + res.du**2 @ w))
    tenth = len(e) // 10
    growth = np.abs(e[-tenth:]).max() / max(np.abs(e[tenth : 2 * tenth]).max(), 1e-300)
    return cost, float(growth)


def long_length(lc, G, n: int) -> int:
    """Samples for six e-folding times of the loop on ``G`` (at least ``n``, at most
    400,000)."""
    rad = spectral_radius(lc, G)
    return n if rad <= 1 else min(400_000, max(n, int(6 / math.log(rad))))


def check_model(name: str, holds: int, seed: int) -> tuple[int, int]:
    spec = model_spec(MODELS[name])
    model, tuning = spec.model, model_tuning(spec)
    t0 = time.perf_counter()
    table = control_tolerances(model, tuning, cache=False)
    t_table = time.perf_counter() - t0
    thr = table.performance_loss
    # the table's own profile: the default σ scaled to keep the nominal loop in its limits
    given = OperatingProfile(table.profile["setpoint_std"], table.profile["hold_samples"])
    profile = given.resolve(model, tuning.horizon)
    n = int(holds * profile.hold)
    r = setpoints(model, profile, n, np.random.default_rng(seed))
    mpc = MPC(model, tuning)
    lc = LinearController.of(mpc)
    runs = {"table": (1.0, r, run_cost(mpc, model.G, r)[0])}
    runs["linear"] = (0.1, 0.1 * r, run_cost(mpc, model.G, 0.1 * r)[0])
    J0 = runs["table"][2]
    ok, total = {"table": 0, "linear": 0}, 0
    scale = table.profile["setpoint_scale"]
    print(
        f"\n{name}: table in {t_table:.2f} s; {n} samples per run, nominal cost {J0:.4g}; "
        f"set-point σ {scale:.3g} × 5 % of each CV's range"
    )
    for c in table.channels:
        i, j = model.output_names.index(c.output), model.input_names.index(c.input)
        for part in PARTS:
            for side, edge in zip((-1, 1), getattr(c, part), strict=True):
                if edge.kind == "limit" and part == "dynamics" and c.integrating and side < 0:
                    continue  # the model's own pole: nothing to test
                value = edge.value
                if edge.kind == "unstable":
                    step = 1.05**side if part != "delay" else None
                    value = value * step if step else value + 0.25 * side
                el = changed(model.G[i, j], part, value, c.integrating, model.sample_time)
                G = replace_element(model.G, i, j, el)
                cells = []
                for key, (factor, rr, J_nom) in runs.items():
                    if edge.kind == "unstable":
                        n_long = long_length(lc, G, n)
                        rng = np.random.default_rng(seed)
                        rr = factor * setpoints(model, profile, n_long, rng)
                        J_nom = run_cost(mpc, model.G, rr)[0]
                    J, growth = run_cost(mpc, G, rr)
                    rise = J / J_nom - 1
                    if edge.kind == "loss":
                        good = abs(rise - thr) <= 0.2 * thr
                    elif edge.kind == "unstable":
                        good = growth > math.e**2 or rise > 10 * thr
                    else:
                        good = rise < 1.2 * thr
                    ok[key] += good
                    extra = f" growth {growth:8.3g}" if edge.kind == "unstable" else ""
                    cells.append(
                        f"{key} {100 * rise:+8.2f} %{extra} {'ok' if good else 'NOT MET'}"
                    )
                total += 1
                print(
                    f"  {c.output}/{c.input} {part:8s} {'low ' if side < 0 else 'high'} "
                    f"{edge.kind:8s} at {value:10.4g}: " + "; ".join(cells)
                )
    print(
        f"{name}: {ok['table']}/{total} edges hold at the table's profile, "
        f"{ok['linear']}/{total} in the linear regime ({time.perf_counter() - t0:.1f} s)"
    )
    return ok["table"], ok["linear"], total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="mill,wood-berry,lv")
    ap.add_argument("--holds", type=int, default=400, help="run length in mean set-point holds")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    results = [check_model(m, args.holds, args.seed) for m in args.models.split(",")]
    ok, lin, total = (sum(x) for x in zip(*results, strict=True))
    print(f"\nall: {ok}/{total} edges hold at the tables' profiles, {lin}/{total} linear")


if __name__ == "__main__":
    main()
