"""Command-line interface: it parses arguments and prints; the layers do the work.

Library errors name the parameter at fault (`MpmkitError.parameter`); `main` adds the flag.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import mpmkit
import mpmkit.data
import mpmkit.detection
import mpmkit.models
import mpmkit.simulation
from mpmkit._cli_args import build_parser
from mpmkit.errors import DataError, MpmkitError, ScenarioError, SettingsError

__all__ = ["build_parser", "main"]

#: Library parameter → the flag that sets it, for error messages.
_FLAGS = {"duration": "--duration", "hours": "--hours", "noise": "--noise", "model": "--model"}
_FLAGS.update(n_cases="--cases", out="--out", columns="--column", time_column="--time-column")
_FLAGS.update(prbs_hold="--prbs-hold", cv_budget="--cv-budget", move_budget="--move-budget")


def _sigmas(text: str, flag: str) -> dict[str, float]:
    """``NAME=VALUE[,NAME=VALUE…]`` as a dict."""
    out: dict[str, float] = {}
    for part in filter(None, text.split(",")):
        name, sep, value = part.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise ScenarioError(f"{flag} {text!r}: expected NAME=VALUE[,NAME=VALUE…]") from None
    return out


def _columns(spec: mpmkit.models.ModelSpec | None, flags: list[str]) -> dict[str, str]:
    out = dict(spec.columns) if spec else {}
    for item in flags:
        tag, sep, name = item.partition("=")
        if not sep or not tag or not name:
            raise DataError(f"--column {item!r}: expected TAG=NAME")
        out[tag] = name
    return out


def _cmd_simulate(args: argparse.Namespace) -> int:
    if not args.out.lower().endswith((".csv", ".parquet", ".pq")):
        raise ScenarioError(f"--out {args.out!r}: output must end in .csv or .parquet")
    spec = mpmkit.models.load_model(args.model)
    model = spec.model
    scenario = mpmkit.simulation.check_scenario_file(
        args.scenario or mpmkit.simulation.default_scenario(model), model
    )
    if args.prbs_hold is not None and args.excitation != "prbs":
        raise SettingsError("--prbs-hold applies to --excitation prbs only")
    if args.excitation not in ("dither", "step", "prbs"):
        if args.dither:
            raise SettingsError("--dither applies to --excitation dither or prbs only")
        if not args.excitation.lower().endswith((".toml", ".csv")):
            raise ScenarioError(
                f"--excitation {args.excitation!r}: use dither, step, prbs, or an excitation "
                "file (.toml recipe or .csv of set-point offsets)"
            )
        excitation = mpmkit.simulation.load_excitation(args.excitation)
        excitation.check(model)
    elif args.excitation == "step":
        excitation = mpmkit.Excitation.step()
    else:
        sigma = _sigmas(args.dither, "--dither") if args.dither else None
        hold = {} if args.prbs_hold is None else {"prbs_hold": args.prbs_hold}
        excitation = mpmkit.Excitation(kind=args.excitation, sigma=sigma, **hold)
        excitation.hold_samples(model)  # a bad hold fails before the run
    rec = mpmkit.simulate(
        model,
        scenario=scenario,
        excitation=excitation,
        duration=args.duration,
        seed=args.seed,
        noise=_sigmas(args.noise, "--noise"),
        disturbances=[mpmkit.Disturbance.parse(d) for d in args.disturbance],
        tuning=mpmkit.MPCTuning.from_dict(spec.mpc, where=f"{spec.source}: [mpc]"),
        progress=sys.stderr.isatty() if args.progress is None else args.progress,
        hours=args.hours,
    )
    rec.meta["command"] = "mpmkit " + " ".join(sys.argv[1:])
    path = rec.write(args.out)
    wall = rec.meta["wall_seconds"]
    rate = rec.n_samples / wall if wall > 0 else float("inf")
    secs = model.sample_time * mpmkit.models.TIME_UNITS.get(model.time_unit, float("nan"))
    print(
        f"simulated {rec.meta['duration']:g} {model.time_unit} ({rec.n_samples} samples of "
        f"{secs:g} s), scenario {scenario.name}, "
        f"excitation {excitation.kind}, seed {args.seed}: {wall:.2f} s, {rate:,.0f} steps/s"
    )
    print(rec.summary())
    if rec.meta["soft_limit_steps"]:
        print(f"note: a CV limit was violated (softly) at {rec.meta['soft_limit_steps']} steps")
    print(f"wrote {path}")
    return 0


def _cmd_diagnose(args: argparse.Namespace) -> int:
    from mpmkit.report import diagnose_record

    spec = None if args.model is None else mpmkit.models.load_model(args.model)
    with warnings.catch_warnings(record=True) as data_notes:
        warnings.simplefilter("always", mpmkit.data.DataWarning)
        record = mpmkit.read_record(
            args.data,
            model=None if spec is None else spec.model,
            columns=_columns(spec, args.column),
            time_column=args.time_column,
            time_unit=args.time_unit,
        )
    tol = mpmkit.detection.Tolerances(
        confidence=args.confidence, direction_confidence=max(0.998, args.confidence)
    )
    pmr_settings = mpmkit.detection.PMRSettings(
        nperseg=args.nperseg, estimator=args.estimator, tolerances=tol
    )
    pcc_settings = mpmkit.detection.PCCSettings(
        mv_signal=args.mv_signal, confidence=args.confidence
    )
    diag = diagnose_record(record, args.method, pmr_settings, pcc_settings)
    for msg in [str(w.message) for w in data_notes] + diag.warnings:
        print(f"warning: {msg}", file=sys.stderr)
    for summary in diag.summaries():
        print(summary.as_text())
        print()
    if args.json:
        print(f"wrote {diag.save(args.json, data=str(args.data))}")
    if args.plot:
        for path in diag.save_plots(args.plot):
            print(f"wrote {path}")
    if args.write_model:
        _write_model(args, diag, spec)
    return 0


def _write_model(args: argparse.Namespace, diag, spec) -> None:
    from pathlib import Path

    from mpmkit.detection import corrected_model, corrected_model_toml

    if diag.pmr is None:
        raise mpmkit.SettingsError("--write-model needs the PMR diagnosis (--method pmr or both)")
    out = Path(args.write_model)
    if out.resolve() == Path(args.data).resolve():
        raise mpmkit.SettingsError(f"--write-model {out} would overwrite the data file")
    out.write_text(corrected_model_toml(diag.pmr, mpc=spec.mpc if spec else None), "utf-8")
    _, changed = corrected_model(diag.pmr)
    names = [
        f"{diag.pmr.model.outputs[i].name}/{diag.pmr.model.inputs[j].name}" for i, j in changed
    ]
    print(f"wrote {out}: {len(changed)} channel(s) re-identified ({', '.join(names) or 'none'})")


def _cmd_campaign(args: argparse.Namespace) -> int:
    from mpmkit.campaign import campaign_summary, report_file, run_campaign

    if args.campaign_command == "report":
        rep = report_file(args.file)
        print(rep.as_text())
        if args.html:
            with open(args.html, "w", encoding="utf-8") as fh:
                fh.write(rep.as_html())
            print(f"wrote {args.html}")
        return 0
    if args.cases is None or args.out is None:
        raise SettingsError("mpmkit campaign needs --cases N and --out FILE.parquet")
    try:
        hours = [float(h) for h in args.hours.split(",")]
    except ValueError:
        raise SettingsError(f"--hours {args.hours!r}: expected H[,H…]") from None
    noise = _sigmas(args.noise, "--noise") if args.noise not in ("", "none") else None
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
    print(campaign_summary(df).replace(" cases ", f" cases in {args.out} ", 1))
    return 0


def _cmd_model_show(args: argparse.Namespace) -> int:
    spec = mpmkit.models.load_model(args.name)
    defaults = mpmkit.MPCTuning().to_dict()
    mpc = spec.mpc or {k: defaults[k] for k in ("horizon", "control_horizon")}
    print(mpmkit.models.model_to_toml(spec.model, mpc), end="")
    return 0


def _exclude_bands(items: list[str]) -> tuple[tuple[str, str], ...]:
    out = []
    for item in items:
        m = re.match(
            r"^\s*([0-9.]+(?:[eE][-+]?[0-9]+)?)\s*-\s*([0-9.]+(?:[eE][-+]?[0-9]+)?)\s*"
            r"(rad/[a-z]+)?\s*$",
            item,
        )
        if m is None:
            raise SettingsError(f"--exclude {item!r}: expected LOW-HIGH with a unit, 0.5-1.0rad/h")
        unit = m.group(3) or ""
        out.append((m.group(1) + unit, m.group(2) + unit))
    return tuple(out)


def _cmd_design(args: argparse.Namespace) -> int:
    import mpmkit.design

    spec = mpmkit.models.load_model(args.model)
    model = spec.model
    hours = mpmkit.models.parse_duration(args.hours, "h", "hours")
    for path in (args.out, args.schedule, args.json, args.plot):
        if path and args.excitation and Path(path).resolve() == Path(args.excitation).resolve():
            raise SettingsError(f"{path}: would overwrite the excitation file it reads")
    if args.out and not args.out.lower().endswith(".toml"):
        raise SettingsError(f"--out {args.out!r}: a recipe is written as .toml")
    if args.schedule and not args.schedule.lower().endswith(".csv"):
        raise SettingsError(f"--schedule {args.schedule!r}: a schedule is written as .csv")
    scenario = mpmkit.simulation.check_scenario_file(args.scenario, model)
    tuning = mpmkit.MPCTuning.from_dict(spec.mpc, where=f"{spec.source}: [mpc]")
    duration = mpmkit.models.convert_time(hours, "h", model.time_unit)

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    say(f"closed loop of {model.name} around plant {scenario.name!r}, {hours:g} h")
    cli = mpmkit.design.ClosedLoopInformation(
        model, scenario, tuning, _sigmas(args.noise, "--noise"), duration, args.seed
    )
    paper = cli.predict(mpmkit.design.paper_dither(model), hours)
    unreachable = None
    if args.excitation:
        recipe = mpmkit.simulation.load_excitation(args.excitation)
        if not isinstance(recipe, mpmkit.simulation.ExcitationRecipe):
            raise SettingsError(
                f"--excitation {args.excitation!r}: a prediction needs a .toml recipe (the "
                "schedule's realisation is one draw of it)"
            )
        other = cli.predict(recipe, hours)
    else:
        d = mpmkit.design.design_excitation(
            cli,
            hours,
            cv_budget=args.cv_budget,
            move_budget=args.move_budget,
            exclude=_exclude_bands(args.exclude),
            progress=say,
        )
        recipe, other, unreachable = d.recipe, d.prediction, d.unreachable
    print(mpmkit.design.comparison_text(model, paper, other, unreachable))
    if not args.excitation:
        print()
        print(recipe.to_toml(), end="")
    if args.out:
        _write_text(args.out, recipe.to_toml())
        say(f"recipe: {args.out}")
    if args.schedule:
        n = round(duration / model.sample_time)
        recipe.schedule(model, n, args.seed).write_csv(args.schedule)
        say(f"set-point offsets: {args.schedule}")
    if args.json:
        doc = {"paper_dither": paper.to_dict(), "excitation": other.to_dict()}
        _write_text(args.json, json.dumps(doc, indent=2, default=float))
        say(f"predictions: {args.json}")
    if args.plot:
        mpmkit.design.plot_prediction(model, paper, other, args.plot)
        say(f"figure: {args.plot}")
    return 0


def _write_text(path: str, text: str) -> None:
    target = Path(path)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.part")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, target)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from mpmkit.report import reproduce

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    case = reproduce(args.out, seed=args.seed, progress=say, show_bars=sys.stderr.isatty())
    print(case.summary().as_text())
    print()
    print(
        f"case study done in {case.timings['total']:.1f} s "
        f"(PMR on {case.settings['hours_dither']:g} h of dither, partial correlation on "
        f"{case.settings['hours_step']:g} h around the JT step)"
    )
    ex = case.excitation
    if ex:
        m, pred = ex["measured"], ex["predicted"]
        for key, label in (("paper", "paper dither"), ("design", "designed excitation")):
            tot = sum(m[key].values())
            print(
                f"experiment 3, {label}, {ex['hours']:g} h with realistic noise: "
                f"{m[key]['right']}/{tot} verdicts right, {m[key]['wrong']} wrong "
                f"(predicted decidable: {pred[key]['decidable']}/{pred[key]['total']})"
            )
    print(f"report: {case.report}")
    return 0


_COMMANDS = {
    "simulate": _cmd_simulate,
    "diagnose": _cmd_diagnose,
    "campaign": _cmd_campaign,
    "model show": _cmd_model_show,
    "reproduce": _cmd_reproduce,
    "design": _cmd_design,
}


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return _COMMANDS[args.command](args)
    except MpmkitError as exc:
        flag = _FLAGS.get(exc.parameter or "")
        print(f"mpmkit: error: {flag + ': ' if flag else ''}{exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"mpmkit: error: {exc.filename or ''}: {exc.strerror}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
