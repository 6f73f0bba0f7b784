"""The argument parser of the ``mpmkit`` command (`mpmkit.cli` runs the commands), and
the readers that turn an option's text into the library's values.

Each sub-command's parser sets ``command`` (its name) for `mpmkit.cli` to dispatch on;
`check_outputs` checks a command's output files before any work.
"""

from __future__ import annotations

import argparse

from mpmkit._cli_outputs import add_source, check_outputs, data_of, read_options
from mpmkit._cli_relevance import add_alarm_cost, add_question, add_tolerances
from mpmkit.detection import DEFAULT_ESTIMATOR
from mpmkit.detection import ESTIMATORS as _ESTIMATORS
from mpmkit.models import TIME_UNITS

__all__ = [
    "ESTIMATORS",
    "FLAGS",
    "build_parser",
    "check_outputs",
    "data_of",
    "read_options",
]

#: PMR estimators: the detection layer's list (imported without the estimators themselves).
ESTIMATORS: tuple[str, ...] = _ESTIMATORS

#: Library parameter → the flag that sets it, for error messages.
FLAGS = {"duration": "--duration", "hours": "--hours", "noise": "--noise", "model": "--model"}
FLAGS.update(n_cases="--cases", out="--out", columns="--column", time_column="--time-column")
FLAGS.update(prbs_hold="--prbs-hold", cv_budget="--cv-budget", move_budget="--move-budget")
FLAGS.update(seed="--seed", null_share="--null-share", workers="--workers")
FLAGS.update(scheduler="--scheduler", confidence="--confidence", disturbance="--disturbance")
FLAGS.update(step_size="--step-size", hold="--duration")


def _add_simulate(sub) -> None:
    sim = sub.add_parser("simulate", help="simulate the plant under MPC and record the data")
    sim.add_argument(
        "--model",
        default=None,
        help="controller model: mill, mill-2013, wood-berry or a TOML file (default: mill; "
        "mill-2013 with --plant nonlinear-mill)",
    )
    sim.add_argument(
        "--plant",
        default=None,
        help="a plant other than the model with a mismatch: nonlinear-mill, the le Roux "
        "(2013) grinding circuit as an ODE (then --scenario is a physical one)",
    )
    sim.add_argument(
        "--scenario",
        default=None,
        help="mismatch: paper, none, wood-berry-drift or a TOML file (default: the model's "
        "[experiment] scenario, paper for the mill, wood-berry-drift for wood-berry; else "
        "none, the plant equal to the model). With --plant: a physical scenario, none, "
        "harder-ore, liner-wear, coarser-feed, hardness-drift or a TOML file of [[change]]s",
    )
    sim.add_argument(
        "--excitation",
        default="dither",
        help="set-point profile: dither, step, prbs, or an excitation file: a .toml recipe "
        "(mpmkit design --out) or a .csv of set-point offsets (default: dither)",
    )
    length = sim.add_mutually_exclusive_group()
    length.add_argument(
        "--duration",
        default=None,
        help="run length: 24h, 1440min, 2d, 90s, or a plain number in the model's time unit "
        "(default: 21600 samples of dither or PRBS, 3600 for a step: 60 h and 10 h for the mill)",
    )
    length.add_argument(
        "--hours", type=float, default=None, help="run length in hours (same as --duration Nh)"
    )
    sim.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    _add_open_loop(sim)
    _add_simulate_signals(sim)
    _add_simulate_outputs(sim)
    sim.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress bar (default: when stderr is a terminal)",
    )
    sim.set_defaults(command="simulate")


def _add_open_loop(sim) -> None:
    """``simulate --open-loop-steps``: a step test instead of the closed loop."""
    sim.add_argument(
        "--open-loop-steps",
        action="store_true",
        help="no MPC: step each MV in turn by --step-size of its range, hold it until its "
        "slowest channel settles (delay + 4 time constants; --duration: each hold) and step "
        "it back: a step test for mpmkit identify",
    )
    sim.add_argument(
        "--step-size",
        type=float,
        default=None,
        help="--open-loop-steps: each step as a share of its MV's range (default: 0.05)",
    )


def _add_simulate_outputs(sim) -> None:
    """The output and the step of ``simulate``."""
    sim.add_argument("--out", required=True, help="output file, .csv or .parquet")
    sim.add_argument(
        "--force", action="store_true", help="overwrite output files that exist (never an input)"
    )
    sim.add_argument(
        "--step-cv",
        default=None,
        help="--excitation step: the CV whose set-point steps (default: the model's "
        "[experiment] step_cv, JT for the mill; else the first CV)",
    )
    sim.add_argument(
        "--step-to",
        type=float,
        default=None,
        help="--excitation step: the new set-point, engineering units (default: the "
        "model's [experiment] step_to; else operating point + 10 %% of the CV range)",
    )


def _add_diagnose(sub) -> None:
    dia = sub.add_parser("diagnose", help="diagnose model-plant mismatch from recorded data")
    dia.add_argument(
        "data", nargs="?", help="recorded data, .csv or .parquet (or --source: a database)"
    )
    add_source(dia)
    dia.add_argument(
        "--model", default=None, help="controller model (default: the model stored in DATA)"
    )
    dia.add_argument(
        "--method",
        default="pmr",
        choices=["pmr", "pcc", "both"],
        help="plant-model ratio, partial correlation, or both (default: pmr)",
    )
    dia.add_argument(
        "--mv-signal",
        default="measured",
        choices=["measured", "setpoint"],
        help="partial correlation: recorded MVs or their set-point-driven part û^r",
    )
    default = DEFAULT_ESTIMATOR
    dia.add_argument(
        "--estimator",
        default=default,
        choices=ESTIMATORS,
        help=f"PMR estimator (default: {default}; auto = set-point instrumented when "
        "set-points move)",
    )
    dia.add_argument(
        "--column",
        action="append",
        default=[],
        metavar="TAG=NAME",
        help="map a data column to a model variable (repeatable; adds to the model file's map)",
    )
    dia.add_argument("--time-column", default="time", help="time column (default: time)")
    _add_missing(dia)
    dia.add_argument(
        "--time-unit",
        default=None,
        choices=list(TIME_UNITS),
        help="unit of a numeric time column (default: the model's)",
    )
    dia.add_argument("--nperseg", type=int, default=None, help="Welch segment length, samples")
    add_question(dia)
    _add_diagnose_outputs(dia)
    dia.set_defaults(command="diagnose")


def _add_missing(parser) -> None:
    parser.add_argument(
        "--missing",
        action="append",
        default=[],
        metavar="TEXT",
        help="a historian's status text read as a missing value (a gap): Bad, 'I/O Timeout' "
        "(repeatable; case ignored)",
    )


def _add_campaign(sub) -> None:
    camp = sub.add_parser(
        "campaign",
        help="Monte Carlo campaign of random mismatches of the mill or of your own model "
        "(or: campaign report FILE)",
    )
    camp.add_argument("--cases", type=int, default=None, help="number of cases")
    camp.add_argument("--seed", type=int, default=0, help="campaign seed (default: 0)")
    camp.add_argument("--hours", default="60", help="run length(s), h: 60 or 24,60,200")
    camp.add_argument("--noise", default="none", help="measurement noise σ per CV, or none")
    camp.add_argument("--null-share", type=float, default=0.2, help="share of null cases")
    camp.add_argument(
        "--model",
        default=None,
        help="a model file (or built-in name) to run the campaign on: each case a random "
        "change of 1-3 of its channels (gain and time constant by ±10-30 %%, delay by 1-3 "
        "samples; see --spread), under its [mpc] tuning (default: the mill, with the paper's "
        "eq. 18 uncertainty)",
    )
    camp.add_argument(
        "--spread",
        type=float,
        default=None,
        help="with --model: relative size of the drawn gain and time-constant changes, "
        "each 1 ± (0.5-1.5)·spread (default: 0.2)",
    )
    camp.add_argument(
        "--plant",
        default=None,
        help="nonlinear-mill: each case a random physical change of the le Roux (2013) "
        "circuit (ore hardness, feed, liner wear) under mill-2013, scored against the "
        "re-linearised truth (default: the linear mill with the paper's uncertainty)",
    )
    camp.add_argument(
        "--excitation",
        choices=("dither", "prbs"),
        default="dither",
        help="set-point excitation of the PMR runs (default: dither, the paper's; prbs: "
        "the same amplitude held 6 samples)",
    )
    camp.add_argument(
        "--workers", type=int, default=None, help="local processes (default: all cores)"
    )
    camp.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    camp.add_argument("--out", default=None, help="results, .parquet (resumable)")
    camp.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_campaign_runs(camp)
    camp.set_defaults(command="campaign", campaign_command=None)
    camp_sub = camp.add_subparsers(dest="campaign_command")
    rep = camp_sub.add_parser("report", help="summarise a campaign file")
    rep.add_argument("file", help="campaign results, .parquet")
    rep.add_argument("--html", default=None, help="also write the report as HTML here")
    rep.add_argument(
        "--force", action="store_true", help="overwrite output files that exist (never an input)"
    )


def _add_design(sub) -> None:
    des = sub.add_parser(
        "design",
        help="predict what an excitation decides, and design one that decides more",
        description="Predict, from the model, its MPC and the noise levels, the Cramér–Rao "
        "bound of the time-domain PMR estimate after --hours of an excitation, and design a "
        "set-point excitation that decides the most verdicts within budgets set as multiples "
        "of the paper dither's CV std and MV move std / travel per hour.",
    )
    des.add_argument("--model", default="mill", help="controller model (default: mill)")
    des.add_argument(
        "--noise",
        required=True,
        help="white measurement-noise σ per CV, model units: PSE=0.0005,JT=0.0005,SLEV=0.05",
    )
    des.add_argument(
        "--hours", default="24", help="test length: 24, 24h, 2d (plain number: hours; default 24)"
    )
    des.add_argument(
        "--scenario",
        default="none",
        help="plant hypothesis the prediction is for: none (matched model, the default), "
        "paper, or a scenario TOML",
    )
    des.add_argument(
        "--cv-budget", type=float, default=1.0, help="CV std ≤ this × the paper dither's"
    )
    des.add_argument(
        "--move-budget",
        type=float,
        default=1.0,
        help="per-MV move std and travel per hour ≤ this × the paper dither's",
    )
    des.add_argument(
        "--exclude",
        action="append",
        default=[],
        help="frequency band to leave out (repeatable): LOW-HIGH with a unit, 0.5-1.0rad/h",
    )
    des.add_argument(
        "--excitation",
        default=None,
        help="predict this excitation file instead of designing one (beside the paper dither)",
    )
    des.add_argument("--seed", type=int, default=0, help="seed of the realisations (default: 0)")
    des.add_argument("--out", default=None, help="write the designed recipe here (.toml)")
    des.add_argument(
        "--schedule", default=None, help="also write its realised set-point offsets (.csv)"
    )
    des.add_argument("--json", default=None, help="write the predictions as JSON here")
    des.add_argument("--plot", default=None, help="write the prediction figure here (.png)")
    des.add_argument(
        "--force", action="store_true", help="overwrite output files that exist (never an input)"
    )
    des.set_defaults(command="design")


def _add_monitor(sub) -> None:
    mon = sub.add_parser(
        "monitor",
        help="roll the diagnosis through a long or growing record and raise alarms",
        description="A moving-window diagnosis: every --every, the gain, time-constant and "
        "delay ratio of every channel over the last --window, with 95 %% intervals and "
        "Table 2 verdicts, as JSON lines and a running text line; alarms when a direction "
        "persists, with the start of the change estimated; noise changes told apart.",
    )
    mon.add_argument(
        "data",
        nargs="?",
        help="a .csv or .parquet file, or a folder of them (name order); or --source",
    )
    add_source(mon, live=True)
    mon.add_argument(
        "--model", default=None, help="controller model (default: the model stored in DATA)"
    )
    mon.add_argument("--window", default="24h", help="window length (default: 24h)")
    mon.add_argument("--every", default="1h", help="update interval (default: 1h)")
    mon.add_argument(
        "--persist", type=int, default=3, help="updates a direction must hold (default: 3)"
    )
    mon.add_argument(
        "--alarm-confidence",
        type=float,
        default=0.999999,
        help="level of the interval an alarm must clear (default: 0.999999)",
    )
    mon.add_argument(
        "--json", default=None, help="write one JSON object per update here (.jsonl, or -)"
    )
    mon.add_argument("--plot", default=None, help="timeline figure (.png, .pdf, .svg)")
    mon.add_argument("--html", default=None, help="timeline page, self-contained (.html)")
    mon.add_argument(
        "--follow",
        action="store_true",
        help="keep reading DATA as it grows until Ctrl-C, SIGTERM or SIGHUP",
    )
    mon.add_argument(
        "--poll", type=float, default=2.0, help="--follow: seconds between reads (default: 2)"
    )
    mon.add_argument(
        "--column", action="append", default=[], metavar="TAG=NAME", help="TAG=NAME (repeatable)"
    )
    mon.add_argument("--time-column", default="time", help="time column (default: time)")
    _add_missing(mon)
    mon.add_argument(
        "--time-unit",
        default=None,
        choices=list(TIME_UNITS),
        help="unit of a numeric time column (default: the model's)",
    )
    add_alarm_cost(mon)
    mon.add_argument("--quiet", action="store_true", help="no running line per update")
    mon.add_argument("--force", action="store_true", help="overwrite existing outputs")
    mon.set_defaults(command="monitor")


def _add_identify(sub) -> None:
    idf = sub.add_parser(
        "identify", help="fit a model file to step-test data (or step-test the nonlinear mill)"
    )
    idf.add_argument("data", nargs="?", help="step-test data (CSV or Parquet)")
    idf.add_argument(
        "--model",
        default=None,
        help="template model: the variables, sample time and each element's form and "
        "starting values (default: the model stored in the data)",
    )
    idf.add_argument(
        "--plant",
        default=None,
        help="step-test this plant instead of reading data: nonlinear-mill (one 0.5 %% "
        "step per MV, 3 h each, from Survey 3)",
    )
    idf.add_argument("--column", action="append", default=[], help="TAG=NAME (repeatable)")
    idf.add_argument(
        "--measurement-delay",
        action="append",
        default=[],
        metavar="CV=TIME",
        help="a CV's known analyser dead time (e.g. PSE=1min, or PSE=1min,JT=1min; a plain "
        "number is in the model's time unit; 0 for none), taken out of the fit and added to "
        "its row's delays (repeatable; --plant nonlinear-mill starts from the circuit's: "
        "PSE, JT 1 min)",
    )
    idf.add_argument("--time-column", default="time", help="time column (default: time)")
    idf.add_argument(
        "--parts",
        type=int,
        choices=(1, 2),
        default=1,
        help="1: every channel in its template's form (default); 2: a channel may come out "
        "a sum of two first-order parts (an inverse response, a lead, an integrator with a "
        "lag) where the second part takes 10 %% of its row's residual away",
    )
    idf.add_argument("--out", required=True, help="the identified model file (.toml)")
    idf.add_argument("--report", default=None, help="identification report (.json)")
    idf.add_argument("--plot", default=None, help="step responses, data and fit (.png)")
    idf.add_argument("--force", action="store_true", help="overwrite existing outputs")
    idf.set_defaults(command="identify")


def _add_audit(sub) -> None:
    aud = sub.add_parser(
        "audit",
        help="diagnose every controller of a site file and rank them by what their mismatch costs",
        description="Diagnose each [[controller]] of SITE (a model file and a data file or "
        "database each) on the local pool or a Dask cluster, save each one's report as it "
        "ends (a rerun redoes only what changed or failed), and write OUT/dashboard.html: "
        "controllers and sub-models ranked by the cost of their mismatch to their MPC, each "
        "linked to its diagnosis report.",
    )
    aud.add_argument("site", help="site file (.toml): [audit] and one [[controller]] per MPC")
    aud.add_argument("--out", default="audit", help="output folder (default: audit)")
    aud.add_argument(
        "--workers", type=int, default=None, help="local processes (default: all cores)"
    )
    aud.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    aud.add_argument(
        "--force", action="store_true", help="diagnose every controller again (none read back)"
    )
    aud.add_argument("--quiet", action="store_true", help="no line per finished controller")
    aud.set_defaults(command="audit")


def _add_others(sub) -> None:
    mod = sub.add_parser("model", help="model files")
    mod_sub = mod.add_subparsers(dest="model_command", required=True)
    show = mod_sub.add_parser("show", help="print a model as a model file (a template)")
    show.add_argument("name", help="built-in model (mill, wood-berry) or a model file")
    show.set_defaults(command="model show")
    check = mod_sub.add_parser(
        "check",
        help="does the model's [mpc] tuning suit its dynamics? (exit 1 on a warning)",
        description="Each channel's delay, time constant and settling in samples against the "
        "prediction horizon; warns when a move's effect falls outside the horizon, advises "
        "on a horizon shorter than the settling, a coarse sample time and channels without "
        "delay, and suggests [mpc] values.",
    )
    check.add_argument("name", help="built-in model (mill, wood-berry) or a model file")
    check.add_argument("--json", default=None, help="also write the findings as JSON here")
    check.add_argument("--force", action="store_true", help="overwrite an existing --json")
    check.set_defaults(command="model check")

    rep = sub.add_parser(
        "reproduce", help="run the grinding mill case study end to end and write the report"
    )
    rep.add_argument(
        "--case",
        choices=("paper", "nonlinear"),
        default="paper",
        help="paper: the paper's linear mill and mismatch (default); nonlinear: the le Roux "
        "(2013) circuit as the plant, a null run and two physical faults against the "
        "re-linearised truth",
    )
    rep.add_argument(
        "--out",
        default=None,
        help="output folder (default: results, or results-nonlinear with --case nonlinear)",
    )
    rep.add_argument("--seed", type=int, default=7, help="seed of the noisy runs (default: 7)")
    rep.add_argument(
        "--excitation",
        choices=("prbs", "dither"),
        default=None,
        help="--case nonlinear: set-point excitation of the scenario runs (default: prbs, "
        "held 1 min; dither: the paper's white dither)",
    )
    rep.set_defaults(command="reproduce")


def _add_campaign_runs(camp) -> None:
    """How a campaign runs and resumes."""
    camp.add_argument(
        "--retry-failed",
        action="store_true",
        help="run again the cases whose rows hold an error (a rerun otherwise skips them)",
    )
    camp.add_argument(
        "--force",
        action="store_true",
        help="start afresh when --out holds a campaign with other arguments (it is deleted)",
    )


def _add_diagnose_outputs(dia) -> None:
    """The estimator settings and output files of ``diagnose``."""
    dia.add_argument(
        "--confidence", type=float, default=0.95, help="confidence level of intervals"
    )
    dia.add_argument(
        "--json", default=None, help="write the diagnosis as JSON here (- for standard output)"
    )
    dia.add_argument(
        "--plot",
        default=None,
        help="write M(ω) here, ΔP(ω) beside it as NAME-phase.EXT and the partial "
        "correlations as NAME-pcc.EXT (.png, .pdf or .svg; none of them is overwritten "
        "without --force)",
    )
    dia.add_argument(
        "--html",
        default=None,
        help="write a self-contained report here (.html): the answer, the intervals, the "
        "figures, the data checks and warnings, the settings",
    )
    dia.add_argument(
        "--write-model",
        default=None,
        metavar="FILE.toml",
        help="write the model with every channel diagnosed 'yes' replaced by its fitted "
        "element (intervals as comments), the others kept",
    )
    dia.add_argument(
        "--force", action="store_true", help="overwrite output files that exist (never an input)"
    )


def _add_simulate_signals(sim) -> None:
    """The noise, dither, PRBS hold and disturbances of ``simulate``."""
    sim.add_argument(
        "--noise",
        default="",
        help="measurement noise σ per CV, model units: PSE=0.0005,JT=0.0005,SLEV=0.05",
    )
    sim.add_argument(
        "--dither",
        default="",
        help="dither σ per CV, model units (default: the model's case study, for the mill "
        "PSE=0.001,JT=0.001,SLEV=0.1; other models 0.5 %% of each CV range)",
    )
    sim.add_argument(
        "--prbs-hold",
        default=None,
        help="PRBS hold for --excitation prbs: a duration, 30min, 0.5h, 90s, or a plain number "
        "in the model's time unit; it must be a whole number of samples (default: 6 samples)",
    )
    sim.add_argument(
        "--disturbance",
        action="append",
        default=[],
        help="unmeasured output disturbance (repeatable), model units, T in the model's time "
        "unit: CV:step@T=SIZE, CV:drift@T=RATE (per time unit), CV:walk[@T]=STD (random walk, "
        "increment σ per sample), CV:arma[@T]=STD,A,C (ARMA(1,1) (1+c/q)/(1-a/q) e, innovation "
        "σ per sample; also std=…,a=…,c=…); the random ones draw from streams of --seed",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mpmkit",
        description="Model-plant mismatch detection for MPC from closed-loop data.",
    )
    from importlib.metadata import version  # reads the installed metadata: at build time only

    parser.add_argument("--version", action="version", version=f"mpmkit {version('mpmkit')}")
    sub = parser.add_subparsers(dest="subcommand", required=True)
    for add in (_add_simulate, _add_diagnose, add_tolerances, _add_monitor, _add_identify):
        add(sub)
    for add in (_add_campaign, _add_audit, _add_design, _add_others):
        add(sub)
    return parser
