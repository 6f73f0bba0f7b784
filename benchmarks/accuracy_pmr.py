"""PMR verdict accuracy against length, noise, estimator and excitation, beside the limit.

Run:  .venv/bin/python benchmarks/accuracy_pmr.py [--seeds N] [--workers W] [--plants …]

For each cell (plant × length × noise × excitation, ``--seeds`` seeds) a run is simulated
once and diagnosed by both estimators (time-domain and spectral). A verdict is right when it
matches the scenario's visible truth (`Scenario.visible_truth`, the rule of
../shared/checks/pmr-paper: a mismatch word and three parameter words per channel; a change
no finite record can see is right as ``none`` or ``inconclusive``); wrong when it names
another direction; otherwise inconclusive. Beside each noisy cell: the share of verdicts the
Cramér–Rao bound says are decidable (`mpmkit.detection.cramer_rao_bound`: its interval
centred on the truth clears the tolerance), the limit of any estimator on those data.

Null runs: scenario ``none`` with realistic noise: share of channels ``yes`` (false alarms)
and, where the bound says ``no`` is decidable, the share of channels that reach ``no``.
"""

from __future__ import annotations

import argparse
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import mpmkit
from mpmkit.detection import (
    PMRSettings,
    Tolerances,
    cramer_rao_bound,
    decidable_verdicts,
    estimate_pmr,
    expected_verdicts,
    pole_limit,
    score_verdicts,
)
from mpmkit.simulation import Excitation, load_scenario

#: plant: (model factory name, mismatch scenario, realistic noise per CV, PRBS hold samples)
PLANTS = {
    "mill": ("mill", "paper", {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}, 180),
    "wood-berry": ("wood-berry", "wood-berry-drift", {"XD": 0.03, "XB": 0.015}, 30),
}
ESTIMATORS = ("time", "spectral")
PARTS = ("gain", "dynamics", "delay")


def model_of(name: str):
    if name == "mill":
        return mpmkit.mill()
    from mpmkit.models import load_model

    return load_model(name).model


def score(channels: list[dict], truth: dict) -> tuple[int, int, int]:
    """(right, wrong, inconclusive) over the mismatch and three parameter verdicts."""
    return score_verdicts(channels, truth)


def null_counts(channels, bounds, ts: float) -> tuple[int, ...]:
    """(channels yes, channels, 'no' where decidable, decidable, 'no' where decidable with
    a 2x margin, decidable with a 2x margin): the bound's half-width below the tolerance,
    and below half of it (what a scattering estimate needs to land inside most times)."""
    tol = Tolerances()

    def margin(b) -> bool:
        half = [tol.z * b.gain_sd, tol.z * b.dynamics_sd, tol.z * b.delay_sd]
        limit = [tol.gain, tol.time_constant, tol.delay_samples * ts]
        if b.integrating:
            limit[1] = pole_limit(ts, tol)
        return all(2 * h < lim for h, lim in zip(half, limit, strict=True))

    can = {(b.output, b.input) for b in bounds if all(b.decidable.values())}
    can2 = {(b.output, b.input) for b in bounds if margin(b)}
    yes = sum(c["mismatch"] == "yes" for c in channels)
    no = [c["mismatch"] == "no" for c in channels]
    key = [(c["output"], c["input"]) for c in channels]
    n1 = sum(n for n, k in zip(no, key, strict=True) if k in can)
    n2 = sum(n for n, k in zip(no, key, strict=True) if k in can2)
    return yes, len(channels), n1, len(can), n2, len(can2)


def widths(res, bounds) -> list[float]:
    """Per gain and time-constant ratio: our interval's half-width over the bound's (1 is
    efficient); parameters on a bound of the fit (integrating poles) are left out."""
    z = Tolerances().z
    by = {(b.output, b.input): b for b in bounds}
    out = []
    for c in res.channels():
        b = by.get((c["output"], c["input"]))
        if b is None:
            continue
        for part, sd in (("gain", b.gain_sd), ("dynamics", b.dynamics_sd)):
            if part == "dynamics" and b.integrating:
                continue
            lo, hi = c[part]["ci"]
            if lo is not None and hi is not None and sd > 0:
                out.append((hi - lo) / 2 / (z * sd))
    return out


#: ``--tolerance``: strict (±5 % / ±0.3 sample) or control (each channel's band from the
#: MPC's cost, `mpmkit.relevance.control_tolerances`); the truth is then the scenario's
#: change judged against the same bands (`channel_truth`).
TOLERANCE = {"name": "strict"}


def _question(model, scenario, tuning):
    """The verdicts' tolerances and the truth under them."""
    if TOLERANCE["name"] == "strict":
        return Tolerances(), scenario.visible_truth(model)
    from mpmkit.relevance import control_tolerances
    from mpmkit.simulation import channel_truth

    tol = control_tolerances(model, tuning).tolerances()
    return tol, channel_truth(model, scenario.plant(model), tol, ratios=False)


def run(job: tuple) -> tuple:
    plant, scen, hours, noisy, excitation, seed, tolerance = job
    TOLERANCE["name"] = tolerance
    model_name, _, noise_sd, hold = PLANTS[plant]
    model = model_of(model_name)
    exc = Excitation(kind="prbs", prbs_hold=hold) if excitation == "prbs" else excitation
    noise = noise_sd if noisy else None
    rec = mpmkit.simulate(
        model=model, scenario=scen, excitation=exc, hours=hours, seed=seed, noise=noise
    )
    scenario = load_scenario(scen)
    tol, truth = _question(model, scenario, rec.tuning)
    bounds = cramer_rao_bound(rec, scenario.plant(model), noise, tol) if noisy else []
    out = {
        "decidable": decidable_verdicts(bounds, truth) if noisy else None,
        "expected": expected_verdicts(bounds, truth) if noisy else None,
    }
    for est in ESTIMATORS:
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = estimate_pmr(rec, PMRSettings(estimator=est, tolerances=tol))
        out[est] = {
            "score": score(res.channels(), truth),
            "width": widths(res, bounds),
            "null": null_counts(res.channels(), bounds, model.sample_time)
            if scen.endswith("none")
            else None,
            "seconds": time.perf_counter() - t0,
        }
    return job, out


def jobs_of(args) -> list[tuple]:
    jobs = []
    for plant in args.plants.split(","):
        scen = PLANTS[plant][1]
        for h in (float(x) for x in args.hours.split(",")):
            for noisy in (False, True):
                for exc in args.excitations.split(","):
                    jobs += [
                        (plant, scen, h, noisy, exc, s, args.tolerance) for s in range(args.seeds)
                    ]
        hours = float(dict(kv.split("=") for kv in args.null_hours.split(","))[plant])
        jobs += [
            (plant, "none", hours, True, "dither", 1000 + s, args.tolerance)
            for s in range(args.null_seeds)
        ]
    return jobs


def report(results, args) -> None:
    cells: dict = {}
    nulls: dict = {}
    for job, out in results:
        plant, scen, h, noisy, exc, _, _ = job
        if scen == "none":
            for est in ESTIMATORS:
                a = nulls.setdefault((plant, est), [0] * 6)
                for k, v in enumerate(out[est]["null"]):
                    a[k] += v
            continue
        for est in ESTIMATORS:
            c = cells.setdefault((plant, h, noisy, exc, est), [0, 0, 0, 0, [], 0.0])
            r, w, u = out[est]["score"]
            c[0] += r
            c[1] += w
            c[2] += u
            c[3] += out["decidable"] or 0
            c[4] += out[est]["width"]
            c[5] += out["expected"] or 0.0
    print(
        f"PMR verdict accuracy, {args.seeds} seeds per cell (right / wrong / inconclusive "
        "of all verdicts; bound = share the Cramér–Rao bound says is decidable; expected = "
        "share an efficient estimate, scattering about the truth by the bound, is expected "
        "to decide under the same rules)"
    )
    head = f"{'plant':<11}{'hours':>6} {'noise':<10}{'excitation':<11}{'estimator':<10}"
    print(
        head + f"{'right':>8}{'wrong':>7}{'incon.':>8}{'bound':>8}{'right/bound':>13}"
        f"{'expected':>10}{'right/exp.':>12}{'width/bound':>13}"
    )
    for key in sorted(cells, key=lambda k: (k[0], k[1], k[2], k[3], k[4] != "time")):
        plant, h, noisy, exc, est = key
        r, w, u, d, wid, ex = cells[key]
        tot = r + w + u
        bound = f"{100 * d / tot:7.1f}%" if noisy else f"{'—':>8}"
        ratio = f"{r / d:12.2f}" if noisy and d else f"{'—':>12}"
        expect = f"{100 * ex / tot:9.1f}%" if noisy else f"{'—':>10}"
        ratio_e = f"{r / ex:12.2f}" if noisy and ex else f"{'—':>12}"
        wid = sorted(wid)
        width = f"{wid[len(wid) // 2]:13.2f}" if wid else f"{'—':>13}"
        print(
            f"{plant:<11}{h:>6g} {'realistic' if noisy else 'none':<10}{exc:<11}{est:<10}"
            f"{100 * r / tot:7.1f}%{w:>7d}{100 * u / tot:7.1f}%{bound}{ratio}{expect}{ratio_e}"
            f"{width}"
        )
    print(f"\nscenario none ({args.null_hours} h), realistic noise, {args.null_seeds} seeds:")
    for (plant, est), (yes, n, no, can, no2, can2) in sorted(nulls.items()):
        share = f"{100 * no / can:.0f} % of {can}" if can else "none decidable"
        share2 = f"{100 * no2 / can2:.0f} % of {can2}" if can2 else "none"
        print(
            f"  {plant:<11}{est:<9} channels 'yes' {yes}/{n} = {100 * yes / n:.1f} %; 'no' "
            f"where the bound can decide it: {share}; with a 2x margin: {share2}"
        )
    for plant in {k[0] for k in cells}:
        for h in sorted({k[1] for k in cells if k[0] == plant}):
            for est in ESTIMATORS:
                ts = sorted(
                    out[est]["seconds"]
                    for job, out in results
                    if job[0] == plant and job[2] == h and job[1] != "none"
                )
                if ts:
                    print(f"diagnosis time {plant} {h:g} h {est}: median {ts[len(ts) // 2]:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds per cell")
    ap.add_argument("--null-seeds", type=int, default=20)
    ap.add_argument(
        "--null-hours",
        default="mill=24,wood-berry=120",
        help="length of the null runs per plant (confirming 'within ±5 %%' takes longest)",
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--hours", default="12,24,60")
    ap.add_argument("--plants", default="mill,wood-berry")
    ap.add_argument("--excitations", default="dither,prbs")
    ap.add_argument("--tolerance", choices=("strict", "control"), default="strict")
    args = ap.parse_args()
    t0 = time.perf_counter()
    jobs = jobs_of(args)
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run, jobs))
    report(results, args)
    print(
        f"wall time {time.perf_counter() - t0:.0f} s with {args.workers} workers, {len(jobs)} runs"
    )


if __name__ == "__main__":
    main()
