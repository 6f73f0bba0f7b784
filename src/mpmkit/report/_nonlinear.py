"""The nonlinear mill case study (`mpmkit reproduce --case nonlinear`).

The plant is the le Roux (2013) circuit (`mpmkit.plants`), the MPC runs on ``mill-2013``
(the LTI model identified from its step tests), and the mismatch is physics, not a
parameter: the ore, the liners. The study runs, in order:

1. the identification of ``mill-2013`` again, with the step responses it was fitted to
   (and a check that it is the shipped model);
2. a closed-loop JT set-point step on the circuit (stability, limits, tracking);
3. per physical scenario (none, harder ore, liner wear) the re-linearised truth, one day of
   closed-loop data with realistic noise under the chosen excitation, and its diagnosis by
   the time-domain PMR (read back from the written file, as ``mpmkit diagnose`` reads it),
   scored against that truth.

Everything is written next to ``report.html``: the data, ``nonlinear.json``, the tables as
text, and the figures.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from mpmkit.data import Record, read_record
from mpmkit.detection import PMRResult, estimate_pmr, score_verdicts
from mpmkit.identification import (
    Identification,
    LinearisedTruth,
    identify_mill_2013,
    linearised_truth,
    plot_identification,
)
from mpmkit.models import ProcessModel, mill_2013, model_differences
from mpmkit.plants import load_physical
from mpmkit.report._case_study import NOISY_DAY, _Clock, _versions
from mpmkit.report._nonlinear_page import (
    _PARTS,
    SETTLE_BAND,
    STEP_AT,
    STEP_HOURS,
    _channel_table,
    render_nonlinear,
)
from mpmkit.report._trajectories import plot_trajectories
from mpmkit.simulation import Excitation, check_seed, simulate

__all__ = ["NonlinearRun", "NonlinearStudy", "nonlinear_study"]

#: The physical scenarios of the study: the null run and two faults.
SCENARIOS = ("none", "harder-ore", "liner-wear")
#: One day of each, with realistic noise.
HOURS = 24.0
#: Relative precision of an identified parameter (the fit's stopping rule, ~3e-4): the
#: study's identification is the shipped mill-2013 when every element agrees to this.
IDENTIFIED_RTOL = 1e-3


@dataclass
class NonlinearRun:
    """One physical scenario: its truth, its day of data and the diagnosis of it.

    Examples
    --------
    >>> study = nonlinear_study("results-nonlinear", scenarios=("none",))  # doctest: +SKIP
    >>> run = study.runs[0]  # doctest: +SKIP
    >>> run.scenario, run.score["wrong"]  # doctest: +SKIP
    ('none', 0)
    """

    scenario: str
    description: str
    truth: LinearisedTruth
    result: PMRResult
    score: dict[str, int]

    def flagged(self) -> list[str]:
        """The channels diagnosed ``yes``, with their parameter words."""
        return [
            f"{c['output']}/{c['input']} ({', '.join(c[p]['verdict'] for p in _PARTS)})"
            for c in self.result.channels()
            if c["mismatch"] == "yes"
        ]

    def beyond_tolerance(self) -> list[str]:
        """The channels whose truth is beyond the tolerance (a mismatch to be found)."""
        return [f"{o}/{i}" for (o, i), t in self.truth.channels.items() if t["mismatch"] == "yes"]

    def to_dict(self) -> dict:
        return {
            "scenario": self.scenario,
            "description": self.description,
            "truth": self.truth.to_dict(),
            "diagnosis": self.result.to_dict(),
            "score": self.score,
            "flagged": self.flagged(),
            "beyond_tolerance": self.beyond_tolerance(),
        }


@dataclass
class NonlinearStudy:
    """What `nonlinear_study` produced.

    Examples
    --------
    >>> study = nonlinear_study("results-nonlinear")  # doctest: +SKIP
    >>> [run.scenario for run in study.runs]  # doctest: +SKIP
    ['none', 'harder-ore', 'liner-wear']
    """

    out: Path
    identification: Identification
    model: ProcessModel
    step: dict
    runs: list[NonlinearRun]
    settings: dict
    files: dict[str, Path] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def report(self) -> Path:
        return self.files["report"]

    def as_text(self) -> str:
        """Per scenario: the truth and the diagnosis channel by channel, and the score."""
        lines = []
        for run in self.runs:
            s = run.score
            lines.append(
                f"{run.scenario}: {run.description}. Verdicts right {s['right']}, wrong "
                f"{s['wrong']}, inconclusive {s['inconclusive']} of "
                f"{s['right'] + s['wrong'] + s['inconclusive']}"
            )
            lines.append(_channel_table(run))
            lines.append("")
        return "\n".join(lines).rstrip()


def _excitation(kind: str) -> Excitation:
    if kind not in ("prbs", "dither"):
        raise ValueError(f"excitation {kind!r}: prbs or dither")
    return Excitation(kind)


def _closed_loop_step(model: ProcessModel, out: Path, files: dict, seed: int) -> dict:
    """The JT set-point step on the circuit under the MPC: tracking and limits."""
    rec = simulate(
        model,
        "none",
        Excitation.step(at=STEP_AT),
        duration=STEP_HOURS,
        seed=seed,
        plant="nonlinear-mill",
    )
    files["step data"] = rec.write(out / "nonlinear_step.parquet")
    fig = plot_trajectories(
        rec,
        f"{model.experiment.step_cv} set-point step "
        f"{model.y_op[model.output_index(model.experiment.step_cv)]:.3f} → "
        f"{model.experiment.step_to} on the nonlinear circuit",
    )
    files["fig_step"] = out / "fig_nonlinear_step.png"
    fig.savefig(files["fig_step"], dpi=90)
    return _tracking(rec)


def _tracking(rec: Record) -> dict:
    """Settling of the stepped CV (within `SETTLE_BAND` of the step, for good), the CVs'
    errors at the end, and the limits."""
    m = rec.model
    cv, step_to = Excitation.step().step_target(m)
    jt = m.output_index(cv)
    after = rec.time >= STEP_AT
    err = np.abs(rec.y[after, jt] - rec.r[after, jt])
    band = SETTLE_BAND * abs(step_to - m.y_op[jt])
    outside = np.flatnonzero(err > band)
    settle = (rec.time[after][outside[-1]] - STEP_AT) if outside.size else 0.0
    if outside.size and outside[-1] == err.size - 1:
        settle = math.nan  # still outside the band at the end: it did not settle
    lo = np.array([v.low for v in m.inputs])
    hi = np.array([v.high for v in m.inputs])
    others = {}
    for i, v in enumerate(m.outputs):
        if i == jt:
            continue
        dev = np.abs(rec.y[after, i] - rec.r[after, i])
        k = int(np.argmax(dev))
        quiet = np.flatnonzero(dev > 0.1 * dev[k])
        others[v.name] = {
            "peak_deviation": float(dev[k]),
            "unit": v.unit,
            "peak_at_h": float(rec.time[after][k] - STEP_AT),
            "within_a_tenth_of_its_peak_after_h": float(rec.time[after][quiet[-1]] - STEP_AT),
        }
    return {
        "stepped": cv,
        "step_to": step_to,
        "jt_settling_h": float(settle),
        "other_cvs": others,
        "final_errors": dict(zip(m.output_names, map(float, rec.y[-1] - rec.r[-1]), strict=True)),
        "jt_final_error_share": float(err[-1] / abs(step_to - m.y_op[jt])),
        # beyond daqp's primal feasibility tolerance (1e-6 of the QP's range-scaled moves)
        "mv_samples_outside_limits": int(
            np.sum((rec.u < lo - 1e-6 * (hi - lo)) | (rec.u > hi + 1e-6 * (hi - lo)))
        ),
        "cv_samples_outside_limits": int(
            np.sum((rec.y < [v.low for v in m.outputs]) | (rec.y > [v.high for v in m.outputs]))
        ),
    }


def _scenario_run(
    model: ProcessModel, name: str, out: Path, files: dict, excitation: str, seed: int, hours
) -> NonlinearRun:
    physical = load_physical(name)
    truth = linearised_truth(physical, model)
    rec = simulate(
        model,
        physical,
        _excitation(excitation),
        duration=hours,
        seed=seed,
        noise=NOISY_DAY,
        plant="nonlinear-mill",
    )
    key = f"{name} data"
    files[key] = rec.write(out / f"nonlinear_{name}.parquet")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = estimate_pmr(read_record(files[key]))
    right, wrong, undecided = score_verdicts(res.channels(), truth.words())
    score = {"right": right, "wrong": wrong, "inconclusive": undecided}
    return NonlinearRun(name, physical.description, truth, res, score)


def plot_against_truth(runs: list[NonlinearRun]) -> Figure:
    """Per scenario (row): the diagnosed gain and time-constant ratios with their 95 %
    intervals against the re-linearised truth, channel by channel, over the tolerance."""
    fig = Figure(figsize=(11, 2.6 * len(runs)), layout="constrained")
    axes = fig.subplots(len(runs), 2, squeeze=False, sharex=True)
    colour = {"yes": "C3", "no": "C2", "inconclusive": "0.55"}
    for r, run in enumerate(runs):
        chans = run.result.channels()
        x = np.arange(len(chans))
        tol = run.result.settings.tolerances
        for c, (part, key, tkey, t_tol) in enumerate(
            (
                ("gain", "ratio", "gain", tol.gain),
                ("dynamics", "time_constant_ratio", "time_constant", tol.time_constant),
            )
        ):
            ax = axes[r][c]
            ax.axhspan(1 - t_tol, 1 + t_tol, color="C2", alpha=0.12, lw=0)
            ax.axhline(1.0, color="0.4", lw=0.6)
            for k, ch in enumerate(chans):
                est = ch[part].get(key)
                lo, hi = ch[part]["ci"]
                if est is not None and lo is not None and hi is not None:
                    shown = float(np.clip(est, 0, 3))
                    off = est != shown  # off the scale: a triangle at the edge it lies past
                    bar = [[max(shown - max(lo, 0), 0)], [max(min(hi, 3) - shown, 0)]]
                    ax.errorbar(
                        k, shown, yerr=bar,
                        fmt=("^" if est > 3 else "v") if off else "o", ms=6 if off else 4,
                        color=colour[ch["mismatch"]], capsize=2, lw=1,
                    )  # fmt: skip
                tv = run.truth.channels[(ch["output"], ch["input"])]["ratios"][tkey]
                if math.isfinite(tv):
                    ax.plot(k, tv, "kx", ms=7, mew=1.5)
            ax.set_ylim(0, 3)
            ax.set_ylabel(f"{'K' if c == 0 else 'τ'} plant / model [–]", fontsize=8)
            ax.set_title(
                f"{run.scenario}: {'static gain' if c == 0 else 'time constant'} ratio "
                "(×: re-linearised truth; band: tolerance; ▲▼: estimate off the scale)",
                fontsize=9,
            )
            ax.grid(True, alpha=0.3)
            ax.set_xticks(x, [f"{ch['output']}/{ch['input']}" for ch in chans], fontsize=7)
    for label, col in colour.items():
        axes[0][0].plot([], [], "o", color=col, label=f"diagnosed {label} (95 % interval)")
    axes[0][0].legend(fontsize=7, loc="upper right")
    return fig


def nonlinear_study(
    out: str | Path = "results-nonlinear",
    seed: int = 7,
    excitation: str = "prbs",
    hours: float = HOURS,
    scenarios: tuple[str, ...] = SCENARIOS,
    progress: Callable[[str], None] | None = None,
) -> NonlinearStudy:
    """Run the nonlinear mill case study and write its data, figures and report to ``out``.

    Parameters
    ----------
    out : path
        Output folder (created).
    seed : int
        Seed of every scenario's run (the same noise and excitation draws in each).
    excitation : {"prbs", "dither"}
        Set-point excitation of the scenario runs: a PRBS held 1 min (default) or the
        paper's white dither, both at the model's dither amplitudes.
    hours : float
        Length of each scenario run, h.
    scenarios : tuple of str
        Physical scenarios (`mpmkit.plants.load_physical` names or files).
    progress : callable, optional
        Receives one line per stage.

    Returns
    -------
    NonlinearStudy
        The identification, the set-point step, one diagnosed run per scenario against its
        re-linearised truth, the files written and the timings.

    Examples
    --------
    What ``mpmkit reproduce --case nonlinear`` runs (about 15 s):

    >>> study = nonlinear_study("results-nonlinear", progress=print)  # doctest: +SKIP
    """
    _excitation(excitation)
    seed = check_seed(seed)
    clock = _Clock(progress or (lambda _msg: None))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    n = 2 + len(scenarios) + 1
    with clock.stage("identify", f"[1/{n}] identifying mill-2013 from step tests of the circuit"):
        idn, model, shipped = _identified(out, files)
    with clock.stage("step", f"[2/{n}] closed-loop JT set-point step on the circuit"):
        step = _closed_loop_step(model, out, files, seed)
    runs = []
    for k, name in enumerate(scenarios):
        msg = f"[{3 + k}/{n}] scenario {name}: re-linearised truth, {hours:g} h, diagnosis"
        with clock.stage(name, msg):
            runs.append(_scenario_run(model, name, out, files, excitation, seed, hours))
    with clock.stage("write", f"[{n}/{n}] writing figures, results and the report"):
        fig = plot_against_truth(runs)
        files["fig_truth"] = out / "fig_nonlinear_truth.png"
        fig.savefig(files["fig_truth"], dpi=90)
        settings = _settings(seed, excitation, hours, model.name, shipped, scenarios)
        study = NonlinearStudy(out, idn, model, step, runs, settings, files)
        files["results"] = out / "nonlinear.json"
        files["results"].write_text(json.dumps(_to_dict(study), indent=2), encoding="utf-8")
        files["tables"] = out / "nonlinear.txt"
        files["tables"].write_text(study.as_text() + "\n", encoding="utf-8")
    study.timings = clock.total()
    files["report"] = out / "report.html"
    files["report"].write_text(render_nonlinear(study), encoding="utf-8")
    return study


def _identified(out: Path, files: dict[str, Path]):
    """(identification, shipped model, whether they agree): ``mill-2013`` identified again
    from step tests of the circuit, its figure written to ``out``."""
    idn = identify_mill_2013()
    model = mill_2013()
    fig = plot_identification(idn)
    files["fig_identification"] = out / "fig_identification.png"
    fig.savefig(files["fig_identification"], dpi=80)
    # the shipped file's elements, to the identification's precision: its stopping rule
    # (ftol = 0.004/n) leaves a parameter within ~3e-4 of the optimum; machines differ
    # in the last digits, so the file's text is no test
    return idn, model, not model_differences(idn.model, model, rtol=IDENTIFIED_RTOL)


def _settings(
    seed: int, excitation: str, hours: float, model: str, shipped: bool, scenarios: tuple
) -> dict:
    """The study's settings as its results and report record them."""
    return {
        "seed": seed,
        "excitation": excitation,
        "hours": hours,
        "noise": NOISY_DAY,
        "model": model,
        "model_is_shipped_identification": shipped,
        "scenarios": list(scenarios),
        "command": f"mpmkit reproduce --case nonlinear --seed {seed} --excitation {excitation}",
        "versions": _versions(),
    }


def _to_dict(study: NonlinearStudy) -> dict:
    return {
        "generator": f"mpmkit {version('mpmkit')}",
        "settings": study.settings,
        "identification": study.identification.to_dict(),
        "closed_loop_step": study.step,
        "runs": [r.to_dict() for r in study.runs],
    }
