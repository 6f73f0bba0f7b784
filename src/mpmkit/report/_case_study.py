"""The grinding mill case study end to end: both experiments, both methods, every table.

`reproduce` runs what the paper did (§6): a JT set-point step 0.45 → 0.50 analysed by
partial correlation (§6.1) and set-point dither analysed by the plant-model ratio (§6.2),
on the paper's mismatch (SPEC §3). It writes the data, then diagnoses the written files
with the same functions and default settings as ``mpmkit diagnose`` (one source of truth),
and renders a self-contained HTML report with the paper's numbers and the analytic truth.
"""

from __future__ import annotations

import json
import platform
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path

import numpy as np

from mpmkit.control import MPCTuning
from mpmkit.data import read_record
from mpmkit.detection import (
    PCCResult,
    PMRResult,
    comparison_summary,
    estimate_pmr,
    partial_correlation,
)
from mpmkit.models import ProcessModel, mill
from mpmkit.report._paper import PAPER_TABLE3, PAPER_TABLE4
from mpmkit.report._trajectories import plot_trajectories
from mpmkit.simulation import DEFAULT_DITHER, DEFAULT_HOURS, Excitation, load_scenario, simulate

__all__ = ["CaseStudy", "reproduce", "table4"]

LOW_BAND = (0.0, 2.0)  # rad/h, for the "initial slope" of M(ω) (paper Table 4, step 2)
HIGH_BAND = (10.0, 300.0)  # rad/h, for the slope of ΔP(ω) (paper Table 4, step 3)


@dataclass
class CaseStudy:
    """What `reproduce` produced: results, tables, files and timings."""

    out: Path
    pmr: PMRResult
    pcc: PCCResult
    table4: dict
    files: dict[str, Path]
    settings: dict
    truth: dict = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def report(self) -> Path:
        return self.files["report"]


def _slope(w: np.ndarray, v: np.ndarray) -> float:
    return float(np.polyfit(w, v, 1)[0]) if w.size >= 2 else float("nan")


def table4(pmr: PMRResult, model: ProcessModel, plant: ProcessModel) -> dict:
    """Paper Table 4 quantities per channel: paper, analytic truth, this tool.

    ``M(0)``: static-gain ratio (integrator-gain ratio for integrating channels) — ours from
    the fit with its interval. ``M slope``: least-squares slope of M(ω) over ω in
    `LOW_BAND`, per rad/h. ``dP slope``: slope of ΔP(ω) over `HIGH_BAND`, rad per rad/h (h).
    Slopes of ours are taken on the fitted ratio over the same grid as the truth's.
    """
    n_out, n_in = model.G.shape
    ts = model.sample_time
    out = {k: {"paper": PAPER_TABLE4[k].tolist()} for k in ("M(0)", "M slope", "dP slope")}
    truth = {k: np.full((n_out, n_in), np.nan) for k in out}
    ours = {k: np.full((n_out, n_in), np.nan) for k in out}
    ci = np.full((n_out, n_in, 2), np.nan)
    w_low = np.linspace(max(pmr.omega[1], LOW_BAND[0]), LOW_BAND[1], 50)
    w_high = np.geomspace(*HIGH_BAND, 200)
    for i in range(n_out):
        for j in range(n_in):
            e, p, fit = model.G[i, j], plant.G[i, j], pmr.fits[i][j]
            if e is None or fit is None:
                continue
            truth["M(0)"][i, j] = p.k / e.k if fit.integrating else p.static_gain / e.static_gain
            ours["M(0)"][i, j] = fit.gain.estimate
            ci[i, j] = fit.gain.ci
            for key, w in (("M slope", w_low), ("dP slope", w_high)):
                t = p.freqresp(w) / e.freqresp(w)
                f = fit.predict(e, w, ts) if np.isfinite(fit.rho) else np.full(w.size, np.nan)
                if key == "M slope":
                    truth[key][i, j], ours[key][i, j] = _slope(w, np.abs(t)), _slope(w, np.abs(f))
                else:
                    tp, fp = np.unwrap(np.angle(t)), np.unwrap(np.angle(f))
                    truth[key][i, j], ours[key][i, j] = _slope(w, tp), _slope(w, fp)
    for k in out:
        out[k]["truth"] = truth[k].tolist()
        out[k]["ours"] = ours[k].tolist()
    out["M(0)"]["ours_ci"] = ci.tolist()
    return out


def _versions() -> dict[str, str]:
    pkgs = ("mpmkit", "numpy", "scipy", "daqp", "pandas", "pyarrow", "matplotlib")
    out = {"python": platform.python_version()}
    for p in pkgs:
        try:
            out[p] = version(p)
        except Exception:  # pragma: no cover - a missing optional package
            out[p] = "?"
    return out


def reproduce(
    out: str | Path = "results",
    seed: int = 7,
    dither_hours: float | None = None,
    step_hours: float | None = None,
    progress: Callable[[str], None] | None = None,
    show_bars: bool = False,
) -> CaseStudy:
    """Run the case study and write data, figures, tables and ``report.html`` to ``out``.

    Parameters
    ----------
    out : path
        Output folder (created).
    seed : int
        Seed of the dither run; the step run (deterministic without noise) uses seed + 1.
    dither_hours, step_hours : float, optional
        Run lengths (default `DEFAULT_HOURS`: 60 h of dither, 10 h with the step at 1 h).
    progress : callable, optional
        Receives one line per stage (the CLI prints them).
    show_bars : bool
        Progress bars of the simulations on standard error.
    """
    from mpmkit.report._html import render_report

    say = progress or (lambda _msg: None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model = mill()
    scenario = load_scenario("paper")
    plant = scenario.plant(model)
    tuning = MPCTuning()
    timings: dict[str, float] = {}
    files: dict[str, Path] = {}
    t_all = time.perf_counter()

    def stage(name: str, msg: str):
        say(msg)
        return name, time.perf_counter()

    # 1. experiments, written as a historian would
    name, t0 = stage("simulate step", "[1/5] simulating the JT set-point step (paper §6.1)")
    step_rec = simulate(
        model,
        scenario,
        Excitation.step(),
        hours=step_hours,
        seed=seed + 1,
        tuning=tuning,
        progress=show_bars,
    )
    files["step data"] = step_rec.write(out / "step.parquet")
    timings[name] = time.perf_counter() - t0
    name, t0 = stage("simulate dither", "[2/5] simulating set-point dither (paper §6.2)")
    dither_rec = simulate(
        model,
        scenario,
        "dither",
        hours=dither_hours,
        seed=seed,
        tuning=tuning,
        progress=show_bars,
    )
    files["dither data"] = dither_rec.write(out / "dither.parquet")
    timings[name] = time.perf_counter() - t0

    # 2. diagnosis of the written files, exactly as `mpmkit diagnose` does it
    name, t0 = stage("diagnose", "[3/5] diagnosing: partial correlation (step), PMR (dither)")
    step_back = read_record(files["step data"])
    dither_back = read_record(files["dither data"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pcc = partial_correlation(step_back)
        pmr = estimate_pmr(dither_back)
    t4 = table4(pmr, model, plant)
    timings[name] = time.perf_counter() - t0

    # 3. figures
    name, t0 = stage("figures", "[4/5] drawing figures")
    truth = scenario.true_ratio(model, pmr.omega)
    figures = {
        "trajectories_step": plot_trajectories(
            step_back, "Experiment 1: JT set-point step 0.45 → 0.50 (paper scenario)"
        ),
        "trajectories_dither": plot_trajectories(
            dither_back, "Experiment 2: white-noise dither on every set-point (paper scenario)"
        ),
        "fig3_partial_correlation": pcc.plot(),
        "fig4_pmr_magnitude": pmr.plot("magnitude", truth=truth),
        "fig5_pmr_phase": pmr.plot("phase", truth=truth),
    }
    for key, fig in figures.items():
        path = out / f"{key}.png"
        fig.savefig(path, dpi=100)
        files[key] = path
    import matplotlib.pyplot as plt

    plt.close("all")
    timings[name] = time.perf_counter() - t0

    # 4. tables and results next to the report
    name, t0 = stage("write", "[5/5] writing tables, results and the report")
    settings = {
        "seed_dither": seed,
        "seed_step": seed + 1,
        "hours_dither": dither_rec.meta["hours"],
        "hours_step": step_rec.meta["hours"],
        "step": Excitation.step().to_dict(model),
        "dither_sigma": dict(DEFAULT_DITHER),
        "sample_time_s": model.sample_time * 3600,
        "time_unit": model.time_unit,
        "scenario": scenario.name,
        "mpc": tuning.to_dict(),
        "Q_diagonal": tuning.weights(model)[0].tolist(),
        "R_diagonal": tuning.weights(model)[1].tolist(),
        "pmr": {
            "estimator": pmr.estimator,
            "nperseg": pmr.nperseg,
            "n_averages": pmr.n_averages,
            "confidence": pmr.settings.tolerances.confidence,
        },
        "pcc": {
            "max_lag": pcc.settings.max_lag,
            "fir_lags": pcc.settings.fir_lags,
            "prefilter": pcc.settings.prefilter,
            "mv_signal": pcc.mv_signal,
        },
        "versions": _versions(),
        "command": "mpmkit " + " ".join(sys.argv[1:]) if sys.argv[0].endswith("mpmkit") else "",
        "default_hours": dict(DEFAULT_HOURS),
    }
    results = {
        "settings": settings,
        "pmr": {**pmr.to_dict(), "data": str(files["dither data"])},
        "pcc": {**pcc.to_dict(), "data": str(files["step data"])},
        "table3": {"ours": pcc.mean.tolist(), "paper": PAPER_TABLE3.tolist()},
        "table4": t4,
    }
    files["results"] = out / "results.json"
    files["results"].write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    files["diagnosis csv"] = out / "diagnosis.csv"
    files["diagnosis csv"].write_text(comparison_summary(pmr, pcc).as_csv(), encoding="utf-8")
    files["table3 csv"] = out / "table3.csv"
    pcc.table3().to_csv(files["table3 csv"])
    files["pmr csv"] = out / "pmr_channels.csv"
    pmr.to_pandas().to_csv(files["pmr csv"], index=False)
    files["pcc csv"] = out / "pcc_channels.csv"
    pcc.to_pandas().to_csv(files["pcc csv"], index=False)
    timings[name] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_all
    truth_table = scenario.visible_truth(model)
    case = CaseStudy(out, pmr, pcc, t4, files, settings, truth_table, timings)
    files["report"] = out / "report.html"
    files["report"].write_text(render_report(case, figures=files), encoding="utf-8")
    return case
