"""Command-line interface: argument parsing only; the work is done by the public API."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

import numpy as np

import mpmkit
import mpmkit.data
import mpmkit.models
import mpmkit.simulation
from mpmkit.errors import MpmkitError, ScenarioError

__all__ = ["main"]


def _parse_sigmas(text: str, flag: str) -> dict[str, float]:
    out: dict[str, float] = {}
    if not text:
        return out
    for part in text.split(","):
        name, sep, value = part.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise ScenarioError(f"{flag} {text!r}: expected NAME=VALUE[,NAME=VALUE…]") from None
    return out


def _spec(name: str) -> mpmkit.models.ModelSpec:
    return mpmkit.models.load_model(name)


def _tuning(spec: mpmkit.models.ModelSpec) -> mpmkit.MPCTuning:
    try:
        return mpmkit.MPCTuning(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in spec.mpc.items()}
        )
    except (TypeError, ValueError) as exc:
        raise mpmkit.ModelError(f"{spec.source}: [mpc]: {exc}") from None


def _columns(spec: mpmkit.models.ModelSpec | None, flags: list[str]) -> dict[str, str]:
    out = dict(spec.columns) if spec else {}
    for item in flags:
        tag, sep, name = item.partition("=")
        if not sep or not tag or not name:
            raise mpmkit.DataError(f"--column {item!r}: expected TAG=NAME")
        out[tag] = name
    return out


def _summary_lines(rec: mpmkit.Record) -> list[str]:
    m = rec.model
    lines = [f"{'variable':<10}{'unit':<10}{'min':>12}{'mean':>12}{'max':>12}{'limits':>22}"]
    for arr, vars_ in ((rec.u, m.inputs), (rec.y, m.outputs)):
        for j, v in enumerate(vars_):
            col = arr[:, j]
            lim = f"[{v.low:g}, {v.high:g}]"
            lines.append(
                f"{v.name:<10}{v.unit:<10}{col.min():>12.5g}{col.mean():>12.5g}"
                f"{col.max():>12.5g}{lim:>22}"
            )
    return lines


def _seconds(model: mpmkit.ProcessModel) -> float:
    return model.sample_time * mpmkit.data.TIME_UNITS.get(model.time_unit, float("nan"))


def _check_out(path: str) -> None:
    if not path.lower().endswith((".csv", ".parquet", ".pq")):
        raise ScenarioError(f"--out {path!r}: output must end in .csv or .parquet")


def _cmd_simulate(args: argparse.Namespace) -> int:
    _check_out(args.out)
    spec = _spec(args.model)
    model = spec.model
    scenario = mpmkit.simulation.check_scenario_file(args.scenario, model)
    if args.excitation == "step":
        excitation = mpmkit.Excitation.step()
    else:
        sigma = _parse_sigmas(args.dither, "--dither") if args.dither else None
        excitation = mpmkit.Excitation(kind=args.excitation, sigma=sigma)
    disturbances = [mpmkit.Disturbance.parse(d) for d in args.disturbance]
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    rec = mpmkit.simulate(
        model,
        scenario=scenario,
        excitation=excitation,
        hours=args.hours,
        seed=args.seed,
        noise=_parse_sigmas(args.noise, "--noise"),
        disturbances=disturbances,
        tuning=_tuning(spec),
        progress=progress,
    )
    rec.meta["command"] = "mpmkit " + " ".join(sys.argv[1:])
    path = rec.write(args.out)
    wall = rec.meta["wall_seconds"]
    rate = rec.n_samples / wall if wall > 0 else float("inf")
    print(
        f"simulated {rec.meta['hours']:g} {model.time_unit} ({rec.n_samples} samples of "
        f"{_seconds(model):g} s), scenario {scenario.name}, "
        f"excitation {excitation.kind}, seed {args.seed}: {wall:.2f} s, {rate:,.0f} steps/s"
    )
    for line in _summary_lines(rec):
        print(line)
    if rec.meta["soft_limit_steps"]:
        print(f"note: a CV limit was violated (softly) at {rec.meta['soft_limit_steps']} steps")
    print(f"wrote {path}")
    return 0


def _truth(result, record) -> np.ndarray | None:
    """Analytic Π(ω) when the record says which scenario made it and the model is its own."""
    scenario = mpmkit.simulation.scenario_from_meta(record.meta)
    if scenario is None:
        return None
    try:
        return scenario.true_ratio(record.model, result.omega)
    except MpmkitError:
        return None


def _cmd_diagnose(args: argparse.Namespace) -> int:
    import json
    import warnings
    from pathlib import Path

    import mpmkit.detection

    spec = None if args.model is None else _spec(args.model)
    with warnings.catch_warnings(record=True) as data_notes:
        warnings.simplefilter("always", mpmkit.data.DataWarning)
        record = mpmkit.read_record(
            args.data,
            model=None if spec is None else spec.model,
            columns=_columns(spec, args.column),
            time_column=args.time_column,
            time_unit=args.time_unit,
        )
    for w in data_notes:
        print(f"warning: {w.message}", file=sys.stderr)
    tol = mpmkit.detection.Tolerances(confidence=args.confidence)
    settings = mpmkit.detection.PMRSettings(
        nperseg=args.nperseg, estimator=args.estimator, tolerances=tol
    )
    pmr = pcc = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", mpmkit.detection.MismatchWarning)
        if args.method in ("pmr", "both"):
            pmr = mpmkit.detection.estimate_pmr(record, settings)
        if args.method in ("pcc", "both"):
            pcc = mpmkit.detection.partial_correlation(
                record,
                mpmkit.detection.PCCSettings(mv_signal=args.mv_signal, confidence=args.confidence),
            )
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    if pmr is not None and pcc is not None:
        print(mpmkit.detection.comparison_summary(pmr, pcc).as_text())
        print()
    for result in (pmr, pcc):
        if result is not None:
            print(result.summary().as_text())
            print()
    if args.json:
        if pmr is not None and pcc is not None:
            doc = {"pmr": pmr.to_dict(), "pcc": pcc.to_dict()}
        else:
            doc = (pmr or pcc).to_dict()
        doc["data"] = str(args.data)
        Path(args.json).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    if args.plot:
        out = Path(args.plot)
        suffix = out.suffix or ".png"
        figures = []
        if pmr is not None:
            truth = _truth(pmr, record)
            figures += [
                (pmr.plot("magnitude", truth=truth), out),
                (pmr.plot("phase", truth=truth), out.with_name(out.stem + "-phase" + suffix)),
            ]
        if pcc is not None:
            path = out if pmr is None else out.with_name(out.stem + "-pcc" + suffix)
            figures.append((pcc.plot(), path))
        for fig, path in figures:
            fig.savefig(path, dpi=110)
            print(f"wrote {path}")
    return 0


def _cmd_campaign(args: argparse.Namespace) -> int:
    from mpmkit.campaign import campaign_report, read_campaign, run_campaign

    if args.campaign_args and args.campaign_args[0] == "report":
        if len(args.campaign_args) != 2:
            raise mpmkit.DataError("usage: mpmkit campaign report FILE.parquet [--html OUT]")
        file = args.campaign_args[1]
        if not os.path.exists(file):
            raise mpmkit.DataError(f"{file}: no such file")
        df = read_campaign(file)
        if df.empty:
            raise mpmkit.DataError(f"{file}: no campaign rows")
        rep = campaign_report(df)
        print(rep.as_text())
        if args.html:
            with open(args.html, "w", encoding="utf-8") as fh:
                fh.write(rep.as_html())
            print(f"wrote {args.html}")
        return 0
    if args.campaign_args:
        raise mpmkit.DataError(f"unexpected argument(s): {' '.join(args.campaign_args)}")
    if args.cases is None or args.out is None:
        raise mpmkit.DataError("mpmkit campaign needs --cases N and --out FILE.parquet")
    try:
        hours = [float(h) for h in args.hours.split(",")]
    except ValueError:
        raise mpmkit.DataError(f"--hours {args.hours!r}: expected H[,H…]") from None
    noise = _parse_sigmas(args.noise, "--noise") if args.noise not in ("", "none") else None
    df = run_campaign(
        args.cases,
        args.seed,
        args.out,
        hours=hours,
        noise=noise,
        workers=args.workers,
        scheduler=args.scheduler,
        null_share=args.null_share,
        progress=not args.quiet,
    )
    errors = int(df.loc[df["error"].notna(), "key"].nunique())
    print(f"{df['key'].nunique()} cases in {args.out} ({errors} with errors)")
    if errors:
        first = df.loc[df["error"].notna(), ["case", "method", "error"]].iloc[0]
        print(f"first error: case {first['case']} {first['method']}: {first['error']}")
    return 0


def _cmd_model_show(args: argparse.Namespace) -> int:
    spec = _spec(args.name)
    mpc = spec.mpc or {
        k: v
        for k, v in mpmkit.MPCTuning().to_dict().items()
        if k in ("horizon", "control_horizon")
    }
    print(mpmkit.models.model_to_toml(spec.model, mpc), end="")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    import mpmkit.detection
    from mpmkit.report import reproduce

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    case = reproduce(args.out, seed=args.seed, progress=say, show_bars=sys.stderr.isatty())
    print(mpmkit.detection.comparison_summary(case.pmr, case.pcc).as_text())
    print()
    print(
        f"case study done in {case.timings['total']:.1f} s "
        f"(PMR on {case.settings['hours_dither']:g} h of dither, partial correlation on "
        f"{case.settings['hours_step']:g} h around the JT step)"
    )
    print(f"report: {case.report}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mpmkit",
        description="Model-plant mismatch detection for MPC from closed-loop data.",
    )
    parser.add_argument("--version", action="version", version=f"mpmkit {mpmkit.__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="simulate the plant under MPC and record the data")
    sim.add_argument("--model", default="mill", help="controller model (default: mill)")
    sim.add_argument(
        "--scenario", default="paper", help="mismatch: paper, none or a TOML file (default: paper)"
    )
    sim.add_argument(
        "--excitation",
        default="dither",
        choices=["dither", "step", "prbs"],
        help="set-point profile (default: dither)",
    )
    sim.add_argument(
        "--hours",
        type=float,
        default=None,
        help="run length, model time unit (default: 21600 samples of dither or PRBS, "
        "3600 for a step: 60 h and 10 h for the mill)",
    )
    sim.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    sim.add_argument(
        "--noise",
        default="",
        help="measurement noise σ per CV, model units: PSE=0.0005,JT=0.0005,SLEV=0.05",
    )
    sim.add_argument(
        "--dither",
        default="",
        help="dither σ per CV, model units (mill default PSE=0.001,JT=0.001,SLEV=0.1; "
        "other models 0.5 %% of each CV range)",
    )
    sim.add_argument(
        "--disturbance",
        action="append",
        default=[],
        help="unmeasured output disturbance CV:step@T=SIZE or CV:drift@T=RATE (repeatable)",
    )
    sim.add_argument("--out", required=True, help="output file, .csv or .parquet")
    sim.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress bar (default: when stderr is a terminal)",
    )
    sim.set_defaults(func=_cmd_simulate)

    dia = sub.add_parser("diagnose", help="diagnose model-plant mismatch from recorded data")
    dia.add_argument("data", help="recorded data, .csv or .parquet (as written by simulate)")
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
    dia.add_argument(
        "--estimator",
        default="auto",
        choices=["auto", "direct", "setpoint"],
        help="PMR estimator (default: auto = set-point instrumented when set-points move)",
    )
    dia.add_argument(
        "--column",
        action="append",
        default=[],
        metavar="TAG=NAME",
        help="map a data column to a model variable (repeatable; adds to the model file's map)",
    )
    dia.add_argument("--time-column", default="time", help="time column (default: time)")
    dia.add_argument(
        "--time-unit",
        default=None,
        choices=["s", "min", "h", "d"],
        help="unit of a numeric time column (default: the model's)",
    )
    dia.add_argument("--nperseg", type=int, default=None, help="Welch segment length, samples")
    dia.add_argument(
        "--confidence", type=float, default=0.95, help="confidence level of intervals"
    )
    dia.add_argument("--json", default=None, help="write the diagnosis as JSON here")
    dia.add_argument("--plot", default=None, help="write M(ω) here and ΔP(ω) beside it (PNG)")
    dia.set_defaults(func=_cmd_diagnose)

    camp = sub.add_parser(
        "campaign",
        help="Monte Carlo campaign of random mismatches (or: campaign report FILE [--html OUT])",
    )
    camp.add_argument("campaign_args", nargs="*", help="'report FILE' to summarise a campaign")
    camp.add_argument("--cases", type=int, default=None, help="number of cases")
    camp.add_argument("--seed", type=int, default=0, help="campaign seed (default: 0)")
    camp.add_argument("--hours", default="60", help="run length(s), h: 60 or 24,60,200")
    camp.add_argument("--noise", default="none", help="measurement noise σ per CV, or none")
    camp.add_argument("--null-share", type=float, default=0.2, help="share of null cases")
    camp.add_argument(
        "--workers", type=int, default=None, help="local processes (default: all cores)"
    )
    camp.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    camp.add_argument("--html", default=None, help="with 'report': write the report as HTML")
    camp.add_argument("--out", default=None, help="results, .parquet (resumable)")
    camp.add_argument("--quiet", action="store_true", help="no progress bar")
    camp.set_defaults(func=_cmd_campaign)

    mod = sub.add_parser("model", help="model files")
    mod_sub = mod.add_subparsers(dest="model_command", required=True)
    show = mod_sub.add_parser("show", help="print a model as a model file (a template)")
    show.add_argument("name", help="built-in model (mill) or a model file")
    show.set_defaults(func=_cmd_model_show)

    rep = sub.add_parser(
        "reproduce", help="run the grinding mill case study end to end and write the report"
    )
    rep.add_argument("--out", default="results", help="output folder (default: results)")
    rep.add_argument("--seed", type=int, default=7, help="seed of the dither run (default: 7)")
    rep.set_defaults(func=_cmd_reproduce)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except MpmkitError as exc:
        print(f"mpmkit: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"mpmkit: error: {exc.filename or ''}: {exc.strerror}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
