"""Command-line interface: it parses arguments (`mpmkit._cli_args`), calls the layers it
needs and prints what they return; `main` adds the flag to an error's parameter."""

from __future__ import annotations

import functools
import os
import signal
import sys
import warnings
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from mpmkit import _cli_args as opt
from mpmkit._cli_args import build_parser
from mpmkit._cli_relevance import profile_of
from mpmkit.errors import MpmkitError, SettingsError
from mpmkit.files import shown, write_text_atomic

__all__ = ["build_parser", "main"]


def _warn(messages) -> None:
    for msg in messages:
        print(f"warning: {msg}", file=sys.stderr)


_say = functools.partial(print, file=sys.stderr, flush=True)


def _cmd_simulate(args) -> int:
    from mpmkit import cases
    from mpmkit import simulation as sim

    opt.check_outputs(args)
    sim.check_seed(args.seed)
    if args.open_loop_steps:
        return _open_loop_steps(args)
    if args.step_size is not None:
        raise SettingsError("--step-size is for --open-loop-steps")
    spec, scenario = cases.simulation_inputs(args.model, args.scenario, args.plant)
    noise = sim.parse_sigmas(args.noise, "--noise")
    typed = (args.excitation, args.dither, args.prbs_hold, args.step_cv, args.step_to)
    excitation = sim.build_excitation(sim.ExcitationOptions(*typed), spec.model, noise)
    run = dict(scenario=scenario, excitation=excitation, duration=args.duration, seed=args.seed)
    run.update(noise=noise, tuning=cases.model_tuning(spec), hours=args.hours, plant=args.plant)
    run.update(disturbances=[sim.Disturbance.parse(d) for d in args.disturbance])
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    rec = sim.simulate(spec.model, progress=progress, **run)
    rec.meta["command"] = "mpmkit " + " ".join(sys.argv[1:])
    _warn(sim.short_run_notes(args.duration, rec.n_samples, spec.model))
    path = rec.write(args.out, force=args.force)
    print("\n".join(sim.run_lines(rec, scenario.name, excitation)))
    _warn(sim.limit_notes(rec))
    print(f"wrote {path}")
    return 0


def _open_loop_steps(args) -> int:
    from mpmkit import cases
    from mpmkit import simulation as sim
    from mpmkit.models import duration_text, parse_duration

    given = [f for f, v in (("--plant", args.plant), ("--disturbance", args.disturbance),
             ("--step-cv", args.step_cv), ("--step-to", args.step_to),
             ("--prbs-hold", args.prbs_hold), ("--dither", args.dither)) if v]  # fmt: skip
    if given:
        raise SettingsError(f"{', '.join(given)}: for the closed loop, not --open-loop-steps")
    spec, scenario = cases.simulation_inputs(args.model, args.scenario, None)
    model, hold = spec.model, None
    if args.duration is not None or args.hours is not None:
        text = args.duration if args.duration is not None else f"{args.hours}h"
        length = parse_duration(text, model.time_unit, "duration")
        hold = max(1, round(length / model.sample_time))
    noise = sim.parse_sigmas(args.noise, "--noise")
    size = sim.DEFAULT_STEP_SIZE if args.step_size is None else args.step_size
    rec = sim.open_loop_steps(model, scenario, size, hold, args.seed, noise)
    rec.meta["command"] = args.command_line
    path = rec.write(args.out, force=args.force)
    for s in rec.meta["steps"]:
        var = model.inputs[model.input_index(s["mv"])]
        held = duration_text(s["hold_samples"] * model.sample_time, model.time_unit)
        print(f"{s['mv']}: step {s['size']:+.4g} {var.unit} at sample {s['start_sample']}, "
              f"held {s['hold_samples']} samples ({held}) and back"
              + (f" (smaller: {s['limited_by']} keeps within half its room to a limit)"
                 if s["limited_by"] else ""))  # fmt: skip
    _warn(sim.limit_notes(rec))
    print(f"wrote {path}")
    return 0


def _cmd_diagnose(args) -> int:
    from mpmkit import cases
    from mpmkit._bands import bands_of
    from mpmkit.detection import PCCSettings, PMRSettings, Tolerances
    from mpmkit.diagnosis import Question
    from mpmkit.report import diagnose_record, diagnosis_html

    opt.check_outputs(args)
    spec = None if args.model is None else cases.model_spec(args.model)
    level = max(Tolerances().direction_confidence, args.confidence)  # never below the default
    tol = Tolerances(confidence=args.confidence, direction_confidence=level)
    pmr = PMRSettings(nperseg=args.nperseg, estimator=args.estimator, tolerances=tol)
    pcc = PCCSettings(mv_signal=args.mv_signal, confidence=args.confidence)
    data = opt.data_of(args)
    name = getattr(data, "where", data)
    record, notes = cases.read_data(data, spec, opt.read_options(args, spec))
    question = Question(args.tolerance, args.performance_loss, profile_of(args))
    question = replace(question, bands=bands_of(spec, args.band))
    diag = diagnose_record(record, args.method, pmr, pcc, question)
    diag.warnings[:0] = [w for w in notes if w not in diag.all_warnings()]
    text = sys.stderr if args.json == "-" else sys.stdout
    # the files first: a reader that stops reading the table (`| head`) loses none of them
    files = dict(json=args.json, plot=args.plot, write_model=args.write_model, force=args.force)
    tuning = record.tuning and record.tuning.to_dict()
    wrote = cases.diagnosis_files(diag, str(name), files, spec, tuning)
    if args.html:
        asked = dict(method=args.method, tolerance=args.tolerance, bands=args.band)
        page = diagnosis_html(diag, str(name), asked, args.command_line)
        wrote.append(f"wrote {shown(write_text_atomic(args.html, page, args.force))}")
    in_tables = {w for r in (diag.pmr, diag.pcc) if r is not None for w in r.warnings}
    _warn([w for w in diag.all_warnings() if w not in in_tables])  # the tables print theirs
    for summary in diag.summaries():
        print(summary.as_text(), file=text)
        print(file=text)
    if args.json == "-":
        sys.stdout.write(diag.to_json(data=str(name)))
    for line in wrote:
        print(line, file=text)
    return 0


def _cmd_tolerances(args) -> int:
    from mpmkit import cases
    from mpmkit import relevance as rel
    from mpmkit._json import dumps

    opt.check_outputs(args)
    spec = cases.model_spec(args.model)
    model, tuning = spec.model, cases.model_tuning(spec)
    loss = rel.DEFAULT_PERFORMANCE_LOSS if args.performance_loss is None else args.performance_loss
    table = rel.control_tolerances(model, tuning, profile_of(args), loss, not args.no_cache)
    wrote = []  # the file first: a reader that stops reading the table loses nothing
    if args.json:
        path = write_text_atomic(args.json, dumps(table.to_dict(), indent=2) + "\n", args.force)
        wrote.append(f"wrote {shown(path)}")
    summary = rel.tolerance_summary(table, model.time_unit, model.sample_time)
    print(summary.as_text(), *wrote, sep="\n")
    return 0


def _cmd_monitor(args) -> int:
    from mpmkit import monitoring as mo
    from mpmkit.cases import model_spec, model_tuning
    from mpmkit.data import SqlSource, read_record, read_sql_since

    opt.check_outputs(args)
    mo.check_poll(args.poll)
    spec = None if args.model is None else model_spec(args.model)
    options = opt.read_options(args, spec)
    window = dict(window=args.window, every=args.every, persist=args.persist)
    window.update(alarm_confidence=args.alarm_confidence, alarm_on=args.alarm_on)
    window.update(performance_loss=args.performance_loss, profile=profile_of(args))
    how = (args.follow, args.poll, args.quiet, args.json, args.plot, args.html, args.force)
    text = sys.stderr if args.json == "-" else sys.stdout
    if args.source is not None and args.source.lower().startswith("opc.tcp://"):
        if spec is None or args.data is not None:
            raise SettingsError("--source opc.tcp://…: give --model, and no DATA")
        nodes = mo.parse_nodes(args.node, spec.model)
        source = mo.OpcUaSource(args.source, nodes, spec.model, model_tuning(spec))
        return mo.run_monitor(source, None, window, mo.WatchSettings(*how), text)
    if args.node:
        raise SettingsError("--node is for --source opc.tcp://… (an OPC UA server)")
    data = opt.data_of(args)
    if isinstance(data, SqlSource):
        read = functools.partial(read_sql_since, data, options.pop("model"), **options)
        return mo.run_monitor(data, read, window, mo.WatchSettings(*how), text)
    return mo.run_monitor(
        Path(data), lambda p: read_record(p, **options), window, mo.WatchSettings(*how), text
    )


def _cmd_identify(args) -> int:
    from mpmkit import cases
    from mpmkit import identification as ident
    from mpmkit.data import read_record

    if (args.data is None) == (args.plant is None):
        raise SettingsError("give step-test data or --plant nonlinear-mill, one of them")
    opt.check_outputs(args)
    spec = None if args.model is None else cases.model_spec(args.model)
    case = None if args.plant is None else cases.plant_case(args.plant)
    if case is not None:
        record = case.step_tests(None if spec is None else spec.model)
    else:
        record = read_record(args.data, **opt.read_options(args, spec))
    delays = ident.parse_measurement_delays(args.measurement_delay, record.model)
    if case is not None:  # the plant's analysers, unless said otherwise per CV
        delays = {**case.measurement_delays(), **delays}
    idn = ident.identify(record, measurement_delays=delays, parts=args.parts)
    print(idn.summary().as_text())
    text = cases.identified_file(idn, spec, case)
    print(f"wrote {write_text_atomic(args.out, text, force=args.force)}")
    command = "mpmkit " + " ".join(sys.argv[1:])
    for line in ident.write_reports(idn, args.report, args.plot, command, args.force):
        print(line)
    return 0


def _cmd_campaign(args) -> int:
    from mpmkit import campaign as ca
    from mpmkit import cases

    if args.campaign_command == "report":
        opt.check_outputs(args, "campaign report")
        rep = ca.report_file(args.file)
        print(rep.as_text())
        if args.html:
            print(f"wrote {write_text_atomic(args.html, rep.as_html(), force=args.force)}")
        return 0
    try:
        df = ca.run_campaign(**cases.campaign_request(vars(args)))
    except (ca.CampaignInterrupted, ca.CampaignIncomplete) as exc:  # not the input's fault
        print(f"mpmkit: {exc}", file=sys.stderr)
        return 130 if isinstance(exc, ca.CampaignInterrupted) else 3
    text, failed = cases.campaign_outcome(df, args.out)
    print(text)
    if failed:
        print(f"{failed} case(s) failed; {cases.RETRY_NOTE}", file=sys.stderr)
    return 1 if failed else 0


def _cmd_audit(args) -> int:
    from mpmkit import audit

    if args.workers is not None and args.workers < 1:
        raise SettingsError(f"--workers {args.workers}: at least 1")
    progress = None if args.quiet else audit.main_progress
    try:
        how = dict(workers=args.workers, scheduler=args.scheduler, force=args.force)
        result = audit.run_audit(args.site, args.out, progress=progress, **how)
    except KeyboardInterrupt:
        print(f"mpmkit: audit interrupted; the finished controllers are saved in {args.out}; "
              "rerun the same command to resume", file=sys.stderr)  # fmt: skip
        return 130
    print(result.as_text(), f"wrote {shown(result.dashboard)}", sep="\n")
    failed = sum(1 for r in result.rows if r.get("error"))
    if failed:
        print(f"{failed} controller(s) failed: their rows say why", file=sys.stderr)
    return 1 if failed else 0


def _cmd_model_show(args) -> int:
    from mpmkit.cases import model_spec, model_tuning
    from mpmkit.models import model_to_toml

    spec = model_spec(args.name)
    tuning = model_tuning(spec)  # a bad [mpc] is reported, not copied into a template
    mpc = spec.mpc or {k: type(tuning)().to_dict()[k] for k in ("horizon", "control_horizon")}
    sys.stdout.write(model_to_toml(spec.model, mpc, spec.columns, spec.forms))
    return 0


def _cmd_model_check(args) -> int:
    from mpmkit._json import dumps
    from mpmkit.cases import model_spec, model_tuning
    from mpmkit.control import check_tuning

    opt.check_outputs(args)
    spec = model_spec(args.name)
    check = check_tuning(spec.model, model_tuning(spec))
    wrote = []  # the file first: a reader that stops reading the table loses nothing
    if args.json:
        path = write_text_atomic(args.json, dumps(check.to_dict(), indent=2) + "\n", args.force)
        wrote.append(f"wrote {shown(path)}")
    print(check.summary().as_text(), *wrote, sep="\n")
    return 0 if check.ok else 1


def _cmd_design(args) -> int:
    from mpmkit import cases
    from mpmkit import design as de
    from mpmkit import simulation as sim
    from mpmkit.models import convert_time, parse_duration

    spec = cases.model_spec(args.model)
    model = spec.model
    hours = parse_duration(args.hours, "h", "hours")
    opt.check_outputs(args)
    sim.check_seed(args.seed)
    noise = sim.parse_sigmas(args.noise, "--noise")
    _warn(de.quiet_cvs_note(model, noise))
    scenario = cases.scenario_for(args.scenario, model)
    duration = convert_time(hours, "h", model.time_unit)
    _say(f"closed loop of {model.name} around plant {scenario.name!r}, {hours:g} h")
    tuning = cases.model_tuning(spec)
    loop = de.ClosedLoopInformation(model, scenario, tuning, noise, duration, args.seed)
    budgets = dict(cv_budget=args.cv_budget, move_budget=args.move_budget, progress=_say)
    exclude = () if args.excitation else sim.parse_bands(args.exclude)
    d = de.design_against_paper(loop, hours, args.excitation, exclude=exclude, **budgets)
    _warn(d.notes)
    text = sys.stderr if args.json == "-" else sys.stdout  # stdout carries the JSON then
    print(d.as_text(model, recipe=not args.excitation), end="", file=text)
    files = de.DesignFiles(args.out, args.schedule, args.json, args.plot, args.force)
    de.write_design(d, model, files, round(duration / model.sample_time), args.seed, _say)
    return 0


def _cmd_reproduce(args) -> int:
    from mpmkit import cases, report

    if args.case == "nonlinear":
        out, excitation = args.out or "results-nonlinear", args.excitation or "prbs"
        study = report.nonlinear_study(out, args.seed, excitation=excitation, progress=_say)
        print(study.as_text(), "", *cases.nonlinear_study_lines(study), sep="\n")
        return 0
    if args.excitation is not None:
        raise SettingsError("--excitation is for --case nonlinear (the paper's case is fixed)")
    bars = sys.stderr.isatty()
    case = report.reproduce(args.out or "results", args.seed, progress=_say, show_bars=bars)
    first = [case.control.answer.summary().as_text(), ""] if case.control else []
    print(*first, case.summary().as_text(), "", *cases.case_study_lines(case), sep="\n")
    return 0


#: Variables OpenBLAS reads for its thread count; the user's setting of any wins.
_BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")


def _one_blas_thread() -> None:
    """One BLAS thread unless the user chose: the fits are many small products, where a
    second thread only adds hand-offs (measured on 2 cores: a 24-h diagnosis 2.9 s on one
    thread, 3.5 s on two; 30 days 13.5 s and 15.1 s), and a busy core makes a threaded
    BLAS many times slower. Takes effect only before numpy is first imported, as here."""
    if not any(v in os.environ for v in _BLAS_THREAD_VARS):
        os.environ["OPENBLAS_NUM_THREADS"] = "1"


def _honour_ctrl_c() -> None:
    """Let SIGINT stop the command (as Ctrl-C does) even when it was started with SIGINT
    ignored, as a shell starts ``cmd &`` without job control: a campaign or a monitor
    asked to stop must save what it has, not run on or die unsaved."""
    try:
        if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    except ValueError:  # not the main thread (main called from a thread): leave it
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; bad input prints one line naming the problem and returns 2."""
    _one_blas_thread()
    args = build_parser().parse_args(argv)
    args.command_line = "mpmkit " + " ".join(sys.argv[1:] if argv is None else argv)
    _honour_ctrl_c()
    try:
        with warnings.catch_warnings():
            default = warnings.showwarning  # the package's warnings as one line each

            def show(message, category, *rest) -> None:
                mine = category.__module__.startswith("mpmkit")
                _warn([message]) if mine else default(message, category, *rest)

            warnings.showwarning = show
            return globals()["_cmd_" + args.command.replace(" ", "_")](args)
    except MpmkitError as exc:
        flag = opt.FLAGS.get(exc.parameter or "")
        print(f"mpmkit: error: {flag + ': ' if flag else ''}{exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader (`| head`) stopped reading: nothing is wrong, say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except KeyboardInterrupt:
        print("mpmkit: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        where = f"{shown(exc.filename)}: " if exc.filename else ""
        print(f"mpmkit: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: one line, and the traceback on request
        if os.environ.get("MPMKIT_DEBUG"):
            raise
        print(
            f"mpmkit: internal error: {type(exc).__name__}: {exc}\n"
            "This is a bug in mpmkit. Rerun with MPMKIT_DEBUG=1 for the traceback and "
            "report it with the command line.",
            file=sys.stderr,
        )
        return 70


if __name__ == "__main__":
    sys.exit(main())
