"""The grinding mill case study end to end: both experiments, both methods, every table.

`reproduce` runs what the paper did (§6): a JT set-point step 0.45 → 0.50 analysed by
partial correlation (§6.1) and set-point dither analysed by the plant-model ratio (§6.2),
on the paper's mismatch (eq. 18). It writes the data, then diagnoses the written files
with the same functions and default settings as ``mpmkit diagnose`` (one source of truth),
and renders a self-contained HTML report with the paper's numbers and the analytic truth.
The dither run is diagnosed by both PMR estimators: the time-domain fit (the default of
``mpmkit diagnose``, whose verdicts lead) and the spectral estimate
(``mpmkit diagnose --estimator spectral``) beside it.
"""

from __future__ import annotations

import json
import platform
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path

import numpy as np

from mpmkit.cases.mill import DEFAULT_HOURS
from mpmkit.cases.mill import DITHER as DEFAULT_DITHER
from mpmkit.control import MPCTuning
from mpmkit.data import Record, read_record
from mpmkit.detection import (
    PCCResult,
    PMRResult,
    PMRSettings,
    Summary,
    comparison_summary,
    estimate_pmr,
    partial_correlation,
    plot_pmr,
    score_verdicts,
)
from mpmkit.models import ProcessModel, convert_time, mill
from mpmkit.report._control import ControlRun, control_run, plot_control
from mpmkit.report._paper import PAPER_TABLE3, PAPER_TABLE4
from mpmkit.report._trajectories import plot_trajectories
from mpmkit.simulation import (
    Excitation,
    Scenario,
    closed_loop_null,
    load_scenario,
    simulate,
)

__all__ = ["CaseStudy", "case_summary", "reproduce", "table4"]

LOW_BAND = (0.0, 2.0)  # rad/h, for the "initial slope" of M(ω) (paper Table 4, step 2)
HIGH_BAND = (10.0, 300.0)  # rad/h, for the slope of ΔP(ω) (paper Table 4, step 3)
#: The spectral estimate shown beside the default (time-domain) one.
SPECTRAL = PMRSettings(estimator="spectral")


@dataclass
class CaseStudy:
    """What `reproduce` produced: results, tables, files and timings.

    Examples
    --------
    >>> study = reproduce("results", dither_hours=24.0)  # doctest: +SKIP
    >>> study.files["report"]  # doctest: +SKIP
    PosixPath('results/report.html')
    """

    out: Path
    pmr: PMRResult
    pcc: PCCResult
    table4: dict
    files: dict[str, Path]
    settings: dict
    truth: dict = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    #: The spectral PMR estimate of the same dither run (``pmr`` is the time-domain one).
    pmr_spectral: PMRResult | None = None
    #: Experiment 3: paper dither vs the designed excitation under realistic noise.
    excitation: dict = field(default_factory=dict)
    #: The dither run under the control-relevant bands, with what each mismatch costs.
    control: ControlRun | None = None

    @property
    def report(self) -> Path:
        return self.files["report"]

    def summary(self) -> Summary:
        """The side-by-side table: time-domain PMR, spectral PMR, partial correlation."""
        return case_summary(self.pmr, self.pcc, self.pmr_spectral)


def case_summary(pmr: PMRResult, pcc: PCCResult, spectral: PMRResult | None = None) -> Summary:
    """`comparison_summary` of ``pmr`` and ``pcc`` with the verdicts of a second (spectral)
    PMR estimate beside those of the first; without one, `comparison_summary` itself."""
    base = comparison_summary(pmr, pcc)
    if spectral is None:
        return base
    by_channel = {(c["output"], c["input"]): c for c in spectral.channels()}
    parts = ("mismatch", "gain", "dynamics", "delay")
    rows = []
    for row in base.rows:
        c = by_channel.get(tuple(row[0].split("/", 1)))
        cells = ["—"] * 4 if c is None else [c["mismatch"]] + [c[k]["verdict"] for k in parts[1:]]
        rows.append((*row[:5], *cells, *row[5:]))
    return Summary(
        title="Model-plant mismatch: plant-model ratio (time-domain estimate, spectral beside) "
        "and partial correlation",
        header=(*base.header[:5], *(f"spectral {k}" for k in parts), *base.header[5:]),
        rows=tuple(rows),
        notes=(
            *base.notes,
            f"PMR columns: the time-domain estimate ({pmr.estimator}, the default of "
            f"'mpmkit diagnose'); spectral columns: the Welch-based estimate "
            f"({spectral.estimator}, 'mpmkit diagnose --estimator spectral').",
        ),
    )


def _slope(w: np.ndarray, v: np.ndarray) -> float:
    return float(np.polyfit(w, v, 1)[0]) if w.size >= 2 else float("nan")


def _ours(
    pmr: PMRResult, model: ProcessModel, grids: dict[str, np.ndarray]
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Table 4 quantities of one estimate: M(0) from the fit with its interval, the slopes
    on the fitted ratio over the truth's grids."""
    n_out, n_in = model.G.shape
    ts = model.sample_time
    ours = {k: np.full((n_out, n_in), np.nan) for k in ("M(0)", *grids)}
    ci = np.full((n_out, n_in, 2), np.nan)
    for i, j, e in model.G:
        fit = pmr.fits[i][j]
        if e is None or fit is None:
            continue
        ours["M(0)"][i, j] = fit.gain.estimate
        ci[i, j] = fit.gain.ci
        for key, w in grids.items():
            f = fit.predict(e, w, ts) if np.isfinite(fit.rho) else np.full(w.size, np.nan)
            v = np.abs(f) if key == "M slope" else np.unwrap(np.angle(f))
            ours[key][i, j] = _slope(w, v)
    return ours, ci


def _truth(
    pmr: PMRResult, model: ProcessModel, plant: ProcessModel, grids: dict[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """Table 4 quantities of the analytic ratio plant/model."""
    n_out, n_in = model.G.shape
    truth = {k: np.full((n_out, n_in), np.nan) for k in ("M(0)", *grids)}
    for i, j, e in model.G:
        p, fit = plant.G[i, j], pmr.fits[i][j]
        if e is None or fit is None:
            continue
        truth["M(0)"][i, j] = p.k / e.k if fit.integrating else p.static_gain / e.static_gain
        for key, w in grids.items():
            t = p.freqresp(w) / e.freqresp(w)
            v = np.abs(t) if key == "M slope" else np.unwrap(np.angle(t))
            truth[key][i, j] = _slope(w, v)
    return truth


def table4(
    pmr: PMRResult,
    model: ProcessModel,
    plant: ProcessModel,
    spectral: PMRResult | None = None,
) -> dict:
    """Paper Table 4 quantities per channel: paper, analytic truth, this tool.

    ``M(0)``: static-gain ratio (integrator-gain ratio for integrating channels) — ours from
    the fit with its interval. ``M slope``: least-squares slope of M(ω) over ω in
    `LOW_BAND`, per rad/h. ``dP slope``: slope of ΔP(ω) over `HIGH_BAND`, rad per rad/h (h).
    Slopes of ours are taken on the fitted ratio over the same grid as the truth's.
    ``ours`` is ``pmr``; with ``spectral`` given, its quantities are added as
    ``ours_spectral`` (and ``ours_spectral_ci`` for M(0)) on the same grids.

    Returns
    -------
    dict
        Per channel ``"OUT/IN"``: ``paper``, ``truth`` and ``ours`` (and ``ours_spectral``),
        each with ``M(0)``, ``M slope`` and ``dP slope``; ``ours_ci`` for M(0).

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.detection import estimate_pmr
    >>> model = mpmkit.mill()
    >>> plant = mpmkit.load_scenario("paper").plant(model)
    >>> pmr = estimate_pmr(mpmkit.simulate(model, "paper", "dither", seed=7))  # doctest: +SKIP
    >>> table4(pmr, model, plant)["PSE/CFF"]["truth"]  # doctest: +SKIP
    """
    grids = {
        "M slope": np.linspace(max(pmr.omega[1], LOW_BAND[0]), LOW_BAND[1], 50),
        "dP slope": np.geomspace(*HIGH_BAND, 200),
    }
    truth = _truth(pmr, model, plant, grids)
    ours, ci = _ours(pmr, model, grids)
    out = {}
    for k in ("M(0)", "M slope", "dP slope"):
        out[k] = {"paper": PAPER_TABLE4[k].tolist(), "truth": truth[k].tolist()}
        out[k]["ours"] = ours[k].tolist()
    out["M(0)"]["ours_ci"] = ci.tolist()
    if spectral is not None:
        ours_s, ci_s = _ours(spectral, model, grids)
        for k in out:
            out[k]["ours_spectral"] = ours_s[k].tolist()
        out["M(0)"]["ours_spectral_ci"] = ci_s.tolist()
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


@dataclass
class _Clock:
    """Times the stages of `reproduce` and announces each."""

    say: Callable[[str], None]
    timings: dict[str, float] = field(default_factory=dict)
    start: float = field(default_factory=time.perf_counter)

    @contextmanager
    def stage(self, name: str, msg: str) -> Iterator[None]:
        self.say(msg)
        t0 = time.perf_counter()
        yield
        self.timings[name] = time.perf_counter() - t0

    def total(self) -> dict[str, float]:
        self.timings["total"] = time.perf_counter() - self.start
        return self.timings


@dataclass(frozen=True)
class _Setup:
    """The paper's case study: the mill model, its mismatch (eq. 18) and the MPC tuning."""

    model: ProcessModel = field(default_factory=mill)
    scenario: Scenario = field(default_factory=lambda: load_scenario("paper"))
    tuning: MPCTuning = field(default_factory=MPCTuning)


@dataclass
class _Runs:
    """The two experiments as written and read back, and their diagnoses."""

    step: Record
    dither: Record
    pcc: PCCResult
    pmr: PMRResult
    spectral: PMRResult
    control: ControlRun


def _simulate(
    setup: _Setup, out: Path, files: dict, clock: _Clock, seed: int, hours, show_bars: bool
) -> tuple[Record, Record]:
    """Both experiments of paper §6 under the paper's mismatch, written as a historian
    would; returns the (step, dither) records as simulated. ``hours``: (dither, step)."""
    model, scenario, tuning = setup.model, setup.scenario, setup.tuning
    with clock.stage("simulate step", "[1/6] simulating the JT set-point step (paper §6.1)"):
        step = simulate(
            model,
            scenario,
            Excitation.step(),
            hours=hours[1],
            seed=seed + 1,
            tuning=tuning,
            progress=show_bars,
        )
        files["step data"] = step.write(out / "step.parquet")
    with clock.stage("simulate dither", "[2/6] simulating set-point dither (paper §6.2)"):
        dither = simulate(
            model,
            scenario,
            "dither",
            hours=hours[0],
            seed=seed,
            tuning=tuning,
            progress=show_bars,
        )
        files["dither data"] = dither.write(out / "dither.parquet")
    return step, dither


def _diagnose(files: dict, plant) -> _Runs:
    """The written files diagnosed exactly as ``mpmkit diagnose`` does: partial correlation
    of the step, both PMR estimates of the dither at the strict tolerances, and the dither
    under the control-relevant bands with what each mismatch costs (against ``plant``'s)."""
    step = read_record(files["step data"])
    dither = read_record(files["dither data"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pcc = partial_correlation(step, null=closed_loop_null)
        pmr = estimate_pmr(dither)
        spectral = estimate_pmr(dither, SPECTRAL)
    return _Runs(step, dither, pcc, pmr, spectral, control_run(dither, plant))


def _figures(setup: _Setup, out: Path, files: dict, runs: _Runs) -> None:
    """Every figure as PNG next to the report. Figs 4–5 analogues: the spectral estimate
    with its band and fit, the time-domain fitted ratio with its band over it."""
    spectral = runs.spectral
    truth = setup.scenario.true_ratio(setup.model, spectral.omega)
    figures = {
        "trajectories_step": plot_trajectories(
            runs.step, "Experiment 1: JT set-point step 0.45 → 0.50 (paper scenario)"
        ),
        "trajectories_dither": plot_trajectories(
            runs.dither, "Experiment 2: white-noise dither on every set-point (paper scenario)"
        ),
        "fig3_partial_correlation": runs.pcc.plot(),
        "fig4_pmr_magnitude": plot_pmr(spectral, "magnitude", truth=truth, overlay=runs.pmr),
        "fig5_pmr_phase": plot_pmr(spectral, "phase", truth=truth, overlay=runs.pmr),
        "fig0_control_cost": plot_control(runs.control),
    }
    for key, fig in figures.items():
        path = out / f"{key}.png"
        fig.savefig(path, dpi=100)
        files[key] = path


def _pmr_settings(pmr: PMRResult) -> dict:
    return {
        "estimator": pmr.estimator,
        "nperseg": pmr.nperseg,
        "n_averages": pmr.n_averages,
        "confidence": pmr.settings.tolerances.confidence,
    }


def _settings(setup: _Setup, seed: int, sims: tuple[Record, Record], runs: _Runs) -> dict:
    """Every setting the case study used, with the package versions."""
    model, tuning = setup.model, setup.tuning
    step, dither = sims
    pcc = runs.pcc
    return {
        "seed_dither": seed,
        "seed_step": seed + 1,
        "hours_dither": dither.meta["hours"],
        "hours_step": step.meta["hours"],
        "step": Excitation.step().to_dict(model),
        "dither_sigma": dict(DEFAULT_DITHER),
        "sample_time_s": convert_time(model.sample_time, model.time_unit, "s"),
        "time_unit": model.time_unit,
        "scenario": setup.scenario.name,
        "mpc": tuning.to_dict(),
        "Q_diagonal": tuning.weights(model)[0].tolist(),
        "R_diagonal": tuning.weights(model)[1].tolist(),
        "pmr": _pmr_settings(runs.pmr),
        "pmr_spectral": _pmr_settings(runs.spectral),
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


def _write_tables(
    out: Path, files: dict, settings: dict, runs: _Runs, t4: dict, excitation: dict
) -> None:
    """results.json and the CSV tables next to the report."""
    pmr, spectral, pcc = runs.pmr, runs.spectral, runs.pcc
    results = {
        "excitation_design": {
            **{k: v for k, v in excitation.items() if k not in ("results", "prediction_text")},
            "diagnoses": {k: r.to_dict() for k, r in excitation["results"].items()},
        },
        "settings": settings,
        "pmr": {**pmr.to_dict(), "data": str(files["dither data"])},
        "pmr_control": {
            **runs.control.diagnosis.to_dict(data=str(files["dither data"])),
            "truth": {f"{o}/{i}": v for (o, i), v in runs.control.truth.items()},
            "score": runs.control.score(),
        },
        "pmr_spectral": {**spectral.to_dict(), "data": str(files["dither data"])},
        "pcc": {**pcc.to_dict(), "data": str(files["step data"])},
        "table3": {"ours": pcc.mean.tolist(), "paper": PAPER_TABLE3.tolist()},
        "table4": t4,
    }
    files["results"] = out / "results.json"
    files["results"].write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    files["diagnosis csv"] = out / "diagnosis.csv"
    summary = case_summary(pmr, pcc, spectral)
    files["diagnosis csv"].write_text(summary.as_csv(), encoding="utf-8")
    files["table3 csv"] = out / "table3.csv"
    pcc.table3().to_csv(files["table3 csv"])
    for key, name, result in (
        ("pmr csv", "pmr_channels.csv", pmr),
        ("pmr spectral csv", "pmr_spectral_channels.csv", spectral),
        ("pcc csv", "pcc_channels.csv", pcc),
    ):
        files[key] = out / name
        result.to_pandas().to_csv(files[key], index=False)


#: Experiment 3: realistic measurement noise (model units) and the test length.
NOISY_DAY = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
NOISY_HOURS = 24.0


def _excitation_experiment(setup: _Setup, out: Path, files: dict, seed: int) -> dict:
    """The designed excitation (`mpmkit.design.mill_design`, default budgets) beside the
    paper dither, both 24 h under realistic noise, each diagnosed by the time-domain PMR;
    with the prediction of both before running."""
    from mpmkit.design import (
        ClosedLoopInformation,
        comparison_text,
        mill_design,
        paper_dither,
        plot_prediction,
    )

    model, scenario = setup.model, setup.scenario
    recipe = mill_design()
    paper = paper_dither(model)
    cli = ClosedLoopInformation(model, scenario, setup.tuning, NOISY_DAY, NOISY_HOURS, seed=seed)
    p_paper, p_design = cli.predict(paper), cli.predict(recipe)
    text = comparison_text(model, p_paper, p_design)
    truth = scenario.visible_truth(model)
    measured = {}
    for key, exc, name in (("paper", paper, "noisy_dither"), ("design", recipe, "noisy_design")):
        rec = simulate(
            model,
            scenario,
            exc,
            hours=NOISY_HOURS,
            seed=seed,
            noise=NOISY_DAY,
            tuning=setup.tuning,
        )
        files[f"{name} data"] = rec.write(out / f"{name}.parquet")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = estimate_pmr(read_record(files[f"{name} data"]))
        measured[key] = {"result": res, "score": _score(res, truth)}
    files["excitation recipe"] = out / "excitation_design.toml"
    files["excitation recipe"].write_text(recipe.to_toml(), encoding="utf-8")
    files["excitation prediction"] = out / "excitation_prediction.txt"
    files["excitation prediction"].write_text(text + "\n", encoding="utf-8")
    fig = plot_prediction(model, p_paper, p_design)
    files["fig_excitation_design"] = out / "fig_excitation_design.png"
    fig.savefig(files["fig_excitation_design"], dpi=90)
    return {
        "noise": NOISY_DAY,
        "hours": NOISY_HOURS,
        "seed": seed,
        "prediction_text": text,
        "predicted": {"paper": p_paper.to_dict(), "design": p_design.to_dict()},
        "measured": {k: v["score"] for k, v in measured.items()},
        "results": {k: v["result"] for k, v in measured.items()},
    }


def _score(res: PMRResult, truth: dict) -> dict:
    right, wrong, undecided = score_verdicts(res.channels(), truth)
    return {"right": right, "wrong": wrong, "inconclusive": undecided}


def reproduce(
    out: str | Path = "results",
    seed: int = 7,
    dither_hours: float | None = None,
    step_hours: float | None = None,
    progress: Callable[[str], None] | None = None,
    show_bars: bool = False,
) -> CaseStudy:
    """Run the case study and write data, figures, tables and ``report.html`` to ``out``.

    ``seed`` seeds the dither run (the step run, noise-free, uses seed + 1); the run lengths
    default to `DEFAULT_HOURS` (60 h of dither, 10 h with the step at 1 h); ``progress``
    receives one line per stage, ``show_bars`` draws progress bars on standard error.

    Returns
    -------
    CaseStudy
        The diagnoses, Table 4, the files written, the settings and the timings.

    Examples
    --------
    >>> study = reproduce("results", progress=print)  # doctest: +SKIP
    """
    from mpmkit.report._html import render_report

    clock = _Clock(progress or (lambda _msg: None))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    setup = _Setup()
    model, scenario = setup.model, setup.scenario
    files: dict[str, Path] = {}
    sims = _simulate(setup, out, files, clock, seed, (dither_hours, step_hours), show_bars)
    msg = "[3/6] diagnosing: partial correlation (step), PMR time-domain and spectral (dither)"
    with clock.stage("diagnose", msg):
        runs = _diagnose(files, scenario.plant(model))
        t4 = table4(runs.pmr, model, scenario.plant(model), spectral=runs.spectral)
    with clock.stage("figures", "[4/6] drawing figures"):
        _figures(setup, out, files, runs)
    msg = "[5/6] experiment 3: designed excitation vs paper dither, 24 h with realistic noise"
    with clock.stage("excitation", msg):
        excitation = _excitation_experiment(setup, out, files, seed)
    with clock.stage("write", "[6/6] writing tables, results and the report"):
        settings = _settings(setup, seed, sims, runs)
        _write_tables(out, files, settings, runs, t4, excitation)
    truth = scenario.visible_truth(model)
    case = CaseStudy(
        out,
        runs.pmr,
        runs.pcc,
        t4,
        files,
        settings,
        truth,
        clock.total(),
        runs.spectral,
        excitation,
        runs.control,
    )
    files["report"] = out / "report.html"
    files["report"].write_text(render_report(case, figures=files), encoding="utf-8")
    return case
