"""Command-line interface: it parses arguments and prints; the layers do the work.

Library errors name the parameter at fault (`MpmkitError.parameter`); `main` adds the flag.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import re
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import mpmkit  # its layers are imported when a command first reaches them (`mpmkit._lazy`)
from mpmkit._cli_args import build_parser
from mpmkit.errors import DataError, MpmkitError, ScenarioError, SettingsError
from mpmkit.files import check_output, shown, write_atomic, write_text_atomic

__all__ = ["build_parser", "main"]

#: Library parameter → the flag that sets it, for error messages.
_FLAGS = {"duration": "--duration", "hours": "--hours", "noise": "--noise", "model": "--model"}
_FLAGS.update(n_cases="--cases", out="--out", columns="--column", time_column="--time-column")
_FLAGS.update(prbs_hold="--prbs-hold", cv_budget="--cv-budget", move_budget="--move-budget")
_FLAGS.update(seed="--seed", null_share="--null-share", workers="--workers")
_FLAGS.update(scheduler="--scheduler", confidence="--confidence", disturbance="--disturbance")


def _sigmas(text: str, flag: str) -> dict[str, float]:
    """``NAME=VALUE[,NAME=VALUE…]`` as a dict."""
    out: dict[str, float] = {}
    for part in filter(None, text.split(",")):
        name, sep, value = part.partition("=")
        try:
            if not sep:
                raise ValueError
            number = float(value)
        except ValueError:
            raise ScenarioError(f"{flag} {text!r}: expected NAME=VALUE[,NAME=VALUE…]") from None
        if name.strip() in out:
            raise ScenarioError(
                f"{flag} {text!r}: {name.strip()} is given twice "
                f"({out[name.strip()]:g} and {number:g}); give it once"
            )
        out[name.strip()] = number
    return out


def _tuning(spec: mpmkit.models.ModelSpec) -> mpmkit.MPCTuning:
    """The model file's ``[mpc]`` table as tuning; errors name the file, line and key."""
    where = f"{spec.source}: [mpc]"
    tuning = mpmkit.MPCTuning.from_dict(spec.mpc, where=where, lines=spec.mpc_lines)
    try:  # the per-variable lists against the model's sizes, with the file's line
        tuning.weights(spec.model)
        tuning.rate_bounds(spec.model)
    except SettingsError as exc:
        line = spec.mpc_lines.get(exc.parameter or "")
        raise mpmkit.ModelError(
            f"{spec.source}:{line}: [mpc] {exc}" if line else f"{where}: {exc}"
        ) from None
    return tuning


def _output(
    path: str | None, args: argparse.Namespace, flag: str, suffixes, *inputs
) -> Path | None:
    """An output file checked before any work: its suffix, not an input, and not an
    existing file unless ``--force``."""
    if path is None:
        return None
    return check_output(
        path,
        force=getattr(args, "force", False),
        inputs=[p for p in inputs if p and Path(p).exists()],
        suffixes=suffixes,
        parameter=flag,
    )


def _warn(messages) -> None:
    for msg in messages:
        print(f"warning: {msg}", file=sys.stderr)


_PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def _columns(flags: list[str]) -> dict[str, str]:
    """The --column TAG=NAME map (the model file's [columns] is read as the default)."""
    out = {}
    for item in flags:
        tag, sep, name = item.partition("=")
        if not sep or not tag or not name:
            raise DataError(f"--column {item!r}: expected TAG=NAME")
        out[tag] = name
    return out


def _cmd_simulate(args: argparse.Namespace) -> int:
    _output(
        args.out,
        args,
        "--out",
        (".csv", ".parquet", ".pq"),
        args.model,
        args.scenario,
        args.excitation,
    )
    mpmkit.simulation.check_seed(args.seed)
    spec = mpmkit.models.load_model(args.model or ("mill-2013" if args.plant else "mill"))
    model = spec.model
    if args.plant:
        mpmkit.simulation.plant_model(args.plant, model)
        scenario = mpmkit.plants.load_physical(args.scenario or "none")
    else:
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
        excitation = mpmkit.Excitation.step(cv=args.step_cv, to=args.step_to)
        excitation.step_target(model)  # a bad CV fails before the run
    else:
        sigma = _sigmas(args.dither, "--dither") if args.dither else None
        hold = {} if args.prbs_hold is None else {"prbs_hold": args.prbs_hold}
        excitation = mpmkit.Excitation(kind=args.excitation, sigma=sigma, **hold)
        excitation.hold_samples(model)  # a bad hold fails before the run
    noise = _sigmas(args.noise, "--noise")
    if isinstance(excitation, mpmkit.Excitation):
        excitation = excitation.resolved(model, noise)
    rec = mpmkit.simulate(
        model,
        scenario=scenario,
        excitation=excitation,
        duration=args.duration,
        seed=args.seed,
        noise=noise,
        disturbances=[mpmkit.Disturbance.parse(d) for d in args.disturbance],
        tuning=_tuning(spec),
        progress=sys.stderr.isatty() if args.progress is None else args.progress,
        hours=args.hours,
        plant=args.plant,
    )
    rec.meta["command"] = "mpmkit " + " ".join(sys.argv[1:])
    _short_run(args.duration, rec.n_samples, model)
    path = rec.write(args.out, force=args.force)
    wall = rec.meta["wall_seconds"]
    rate = f"{rec.n_samples / wall:,.0f} steps/s" if wall > 0 else "too short to time"
    secs = model.sample_time * mpmkit.models.TIME_UNITS.get(model.time_unit, float("nan"))
    print(
        f"simulated {rec.meta['duration']:g} {model.time_unit} ({rec.n_samples} samples of "
        f"{secs:g} s){' on the ' + args.plant if args.plant else ''}, scenario {scenario.name}, "
        f"excitation {excitation.kind}, seed {args.seed}: {wall:.2f} s, {rate}"
    )
    print(_excitation_line(excitation, model))
    print(_noise_line(noise, model))
    print(rec.summary())
    if rec.meta["soft_limit_steps"]:
        print(f"note: a CV limit was violated (softly) at {rec.meta['soft_limit_steps']} steps")
    _warn(mpmkit.simulation.limit_notes(rec))
    print(f"wrote {path}")
    return 0


def _short_run(duration: str | None, n: int, model: mpmkit.ProcessModel) -> None:
    """Warn of a run of a few samples from a unitless ``--duration`` (24 on a model in
    seconds is 24 s): the diagnosis would then refuse it as too little data."""
    try:
        plain = duration is not None and float(duration) > 0
    except ValueError:
        plain = False
    if plain and n < 100:
        _warn(
            [
                f"--duration {duration} is in the model's time unit ({model.time_unit}): "
                f"{n} samples; give a unit (e.g. --duration {duration}h) for a longer run"
            ]
        )


def _noise_line(noise: dict | None, model: mpmkit.ProcessModel) -> str:
    """The measurement noise the run added, and the CVs it left clean (a partial --noise)."""
    if not noise:
        return "measurement noise: none (--noise CV=σ,… adds white noise to the CVs)"
    given = [
        f"{v.name}={noise[v.name]:g} {v.unit}".rstrip() for v in model.outputs if v.name in noise
    ]
    clean = [v.name for v in model.outputs if v.name not in noise]
    tail = f"; none on {', '.join(clean)} (not in --noise)" if clean else ""
    return f"measurement noise σ: {', '.join(given)}{tail}"


def _excitation_line(excitation, model: mpmkit.ProcessModel) -> str:
    """What the set-points did, in words and units."""
    if not isinstance(excitation, mpmkit.Excitation):
        return f"excitation file {excitation.name}: set-point offsets on " + ", ".join(
            getattr(excitation, "cvs", None) or list(excitation.signals)
        )
    if excitation.kind == "step":
        cv, to = excitation.step_target(model)
        var = model.outputs[model.output_index(cv)]
        return (
            f"step: set-point of {cv} from {var.op:g} to {to:g} {var.unit} at "
            f"{excitation.step_at:g} {model.time_unit} (choose with --step-cv/--step-to)"
        )
    units = {v.name: v.unit for v in model.outputs}
    parts = ", ".join(
        f"{k}={v:g} {units[k]}".rstrip() for k, v in excitation.sigmas(model).items()
    )
    return f"{excitation.kind} σ per CV set-point: {parts}"


def _cmd_diagnose(args: argparse.Namespace) -> int:
    from mpmkit.report import diagnose_record

    inputs = (args.data, args.model)
    to_stdout = args.json == "-"
    if not to_stdout:
        _output(args.json, args, "--json", (".json",), *inputs)
    if args.plot:
        _output(args.plot, args, "--plot", _PLOT_SUFFIXES, *inputs)
        base = Path(args.plot)
        for tag in ("-phase", "-pcc"):
            _output(
                str(base.with_name(base.stem + tag + base.suffix)), args, "--plot", None, *inputs
            )
    _output(args.write_model, args, "--write-model", (".toml",), *inputs)
    spec = None if args.model is None else mpmkit.models.load_model(args.model)
    tol = mpmkit.detection.Tolerances(
        confidence=args.confidence, direction_confidence=max(0.998, args.confidence)
    )
    pmr_settings = mpmkit.detection.PMRSettings(
        nperseg=args.nperseg, estimator=args.estimator, tolerances=tol
    )
    pcc_settings = mpmkit.detection.PCCSettings(
        mv_signal=args.mv_signal, confidence=args.confidence
    )
    with warnings.catch_warnings(record=True) as data_notes:
        warnings.simplefilter("always", mpmkit.data.DataWarning)
        record = mpmkit.read_record(
            args.data,
            model=None if spec is None else spec.model,
            columns=_columns(args.column),
            default_columns=spec.columns if spec else None,
            time_column=args.time_column,
            time_unit=args.time_unit,
            missing=args.missing,
        )
    if spec is not None and record.tuning is None:
        # a historian export: the controller's horizon is the model file's [mpc]
        # (the defaults when it has none: a guess, which the PCC's closed-loop null needs not)
        source = "model file" if spec.mpc else "defaults"
        record = dataclasses.replace(record, tuning=_tuning(spec), tuning_source=source)
    diag = diagnose_record(record, args.method, pmr_settings, pcc_settings)
    diag.warnings[:0] = [
        str(w.message) for w in data_notes if str(w.message) not in diag.all_warnings()
    ]
    text = sys.stderr if to_stdout else sys.stdout
    # the files first: a reader that stops reading the table (`| head`) loses none of them
    wrote = []
    if args.json and not to_stdout:
        wrote.append(f"wrote {diag.save(args.json, data=str(args.data), force=args.force)}")
    if args.plot:
        wrote += [f"wrote {p}" for p in diag.save_plots(args.plot, force=args.force)]
    if args.write_model:
        wrote.append(_write_model(args, diag, spec, record.tuning and record.tuning.to_dict()))
    in_tables = {w for r in (diag.pmr, diag.pcc) if r is not None for w in r.warnings}
    _warn([w for w in diag.all_warnings() if w not in in_tables])  # the tables print theirs
    for summary in diag.summaries():
        print(summary.as_text(), file=text)
        print(file=text)
    if to_stdout:
        sys.stdout.write(diag.to_json(data=str(args.data)))
    for line in wrote:
        print(line, file=text)
    return 0


def _write_model(args: argparse.Namespace, diag, spec, tuning: dict | None) -> str:
    """The corrected model file: the ``[mpc]`` table of the model file given, else the
    tuning the data file recorded (a model taken from the data keeps its controller)."""
    from mpmkit.detection import corrected_model, corrected_model_toml

    if diag.pmr is None:
        raise mpmkit.SettingsError("--write-model needs the PMR diagnosis (--method pmr or both)")
    mpc = spec.mpc if spec else {k: v for k, v in (tuning or {}).items() if v is not None}
    toml = corrected_model_toml(
        diag.pmr,
        mpc=mpc,
        columns=spec.columns if spec else None,
        forms=spec.forms if spec else None,
    )
    out = write_text_atomic(args.write_model, toml, force=args.force)
    _, changed = corrected_model(diag.pmr)
    names = [
        f"{diag.pmr.model.outputs[i].name}/{diag.pmr.model.inputs[j].name}" for i, j in changed
    ]
    return f"wrote {out}: {len(changed)} channel(s) re-identified ({', '.join(names) or 'none'})"


class _Stop(Exception):
    """SIGTERM, raised in the main thread where Ctrl-C would be."""


def _cmd_monitor(args: argparse.Namespace) -> int:
    from mpmkit import monitoring

    inputs = (args.data, args.model)
    to_stdout = args.json == "-"
    if not to_stdout:
        _output(args.json, args, "--json", (".jsonl", ".json"), *inputs)
    _output(args.plot, args, "--plot", _PLOT_SUFFIXES, *inputs)
    _output(args.html, args, "--html", (".html", ".htm"), *inputs)
    if not (math.isfinite(args.poll) and 0.05 <= args.poll <= 3600):
        raise SettingsError(f"--poll {args.poll!r}: seconds from 0.05 to 3600")
    spec = None if args.model is None else mpmkit.models.load_model(args.model)
    columns = _columns(args.column)

    def read(path: Path) -> mpmkit.data.Record:
        return mpmkit.read_record(
            path,
            model=None if spec is None else spec.model,
            columns=columns,
            default_columns=spec.columns if spec else None,
            time_column=args.time_column,
            time_unit=args.time_unit,
            missing=args.missing,
        )

    data = Path(args.data)
    first = _first_record(data, read, args.follow, args.poll)
    tol = mpmkit.detection.Tolerances()
    settings = monitoring.MonitorSettings(
        window=args.window,
        every=args.every,
        tolerances=tol,
        persist=args.persist,
        alarm_confidence=_alarm_confidence(args.alarm_confidence, tol),
        history=100,  # the JSON lines hold every update; memory holds the last ones
    )
    mon = monitoring.Monitor(first.model, settings)
    text = sys.stderr if to_stdout else sys.stdout
    stopped, failed = _monitor_loop(args, monitoring.Follower(data, mon, read), text)
    if not mon.updates:
        unit, ts = first.model.time_unit, first.model.sample_time
        msg = (
            f"no window: {mon.n_seen} samples read ({mon.n_seen * ts:g} {unit}); the first "
            f"window needs {(mon.n_warm + mon.n_window) * ts:g} {unit} (a warm-up and the "
            "reference window)" + ("; no timeline written" if args.plot or args.html else "")
        )
        if not args.follow and failed is None:
            raise DataError(f"{data}: {msg}")
        print(msg, file=text)
    else:
        _monitor_outputs(args, mon, data, text)
    if stopped:
        print("stopped", file=text)
    if failed is not None:
        print(f"mpmkit: error: {failed}", file=sys.stderr)
        return 2
    return 0


def _monitor_loop(args: argparse.Namespace, follower, text) -> tuple[bool, Exception | None]:
    """Read, update and print until the data end (or, with --follow, a stop); returns
    (stopped by a signal, the error that ended a --follow run)."""
    import signal
    import time

    mon = follower.monitor
    unit = mon.model.time_unit
    to_stdout = args.json == "-"
    sink = (
        sys.stdout
        if to_stdout
        else (open(args.json, "w", encoding="utf-8") if args.json else None)
    )
    previous = signal.signal(signal.SIGTERM, _raise_stop)
    said = 0
    try:
        while True:
            windows = follower.update()
            for note in follower.notes[said:]:
                print(f"warning: {note}", file=sys.stderr)
            said = len(follower.notes)
            for w in windows:
                if sink is not None:
                    sink.write(json.dumps(w.to_dict(), allow_nan=False, default=_no_nan) + "\n")
                    sink.flush()
                if not args.quiet:
                    print(w.line(unit), file=text, flush=True)
                for a in w.alarms:
                    print(a.text(), file=text, flush=True)
            if not args.follow:
                return False, None
            time.sleep(args.poll)
    except (KeyboardInterrupt, _Stop):
        return True, None
    except MpmkitError as exc:  # bad data arriving: what came before is kept and drawn
        if not args.follow:
            raise
        return False, exc
    finally:
        signal.signal(signal.SIGTERM, previous)
        follower.close()
        if sink is not None and sink is not sys.stdout:
            sink.close()


def _monitor_outputs(args: argparse.Namespace, mon, data: Path, text) -> None:
    """The summary line, and the timeline figure and page when asked for."""
    from mpmkit import monitoring

    rates, unit = mon.rates, mon.model.time_unit
    n_model = sum(a.kind == "model" for a in mon.alarms)
    print(
        f"{mon.updates} updates, {n_model} model alarms, {len(mon.alarms) - n_model} noise "
        f"changes; reference window {mon.reference[0]:g}–{mon.reference[1]:g} {unit}; the "
        f"intervals imply at most {sorted(rates)[len(rates) // 2]:.3g} false model alarms "
        "per 30 days",
        file=text,
    )
    if args.plot:
        fig = monitoring.plot_timeline(mon)
        fmt = Path(args.plot).suffix.lstrip(".").lower()
        write_atomic(args.plot, lambda tmp: fig.savefig(tmp, dpi=100, format=fmt), args.force)
        print(f"figure: {args.plot}", file=text)
    if args.html:
        page = monitoring.timeline_html(mon, str(data))
        print(f"report: {write_text_atomic(args.html, page, force=args.force)}", file=text)


def _raise_stop(signum, frame) -> None:
    raise _Stop


def _no_nan(v):
    raise TypeError(f"{v!r} is not JSON")


def _alarm_confidence(level: float, tol) -> float:
    from mpmkit.limits import MAX_CONFIDENCE

    if not (math.isfinite(level) and tol.direction_confidence <= level <= MAX_CONFIDENCE):
        raise SettingsError(
            f"--alarm-confidence {level!r}: from {tol.direction_confidence} (the verdicts' "
            f"direction level) to {MAX_CONFIDENCE}"
        )
    return level


def _first_record(data: Path, read, follow: bool, poll: float) -> mpmkit.data.Record:
    """The first readable record under ``data`` (its model is the monitor's); with
    ``follow``, waited for while the file is empty or holds no data row yet."""
    import time

    from mpmkit.monitoring import NOT_YET, data_files

    if not data.exists():
        raise DataError(f"{data}: no such file or folder")
    while True:
        files = data_files(data)
        try:
            if not files:
                raise DataError(f"{data}: no .csv or .parquet file in the folder")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return read(files[0])
        except DataError as exc:
            waiting = any(w in str(exc) for w in (*NOT_YET, "no .csv"))
            if not (follow and waiting):
                raise
        try:
            time.sleep(poll)
        except KeyboardInterrupt:
            raise SettingsError("stopped before any data arrived") from None


def _measurement_delays(items: list[str], model) -> dict[str, float]:
    """``CV=TIME[,CV=TIME…]`` arguments as delays in the model's time unit (0 allowed)."""
    out: dict[str, float] = {}
    for item in (x for arg in items for x in arg.split(",")):
        cv, sep, text = item.strip().partition("=")
        if not sep or not cv:
            raise SettingsError(f"--measurement-delay {item!r}: give CV=TIME, e.g. PSE=1min")
        if cv in out:
            raise SettingsError(f"--measurement-delay: {cv} given twice")
        if re.fullmatch(r"\s*0*\.?0*\s*[a-z]*\s*", text) and re.search(r"0", text):
            out[cv] = 0.0  # none (a duration must otherwise be positive)
        else:
            out[cv] = mpmkit.models.parse_duration(
                text, model.time_unit, f"measurement delay {cv}"
            )
    return out


def _cmd_identify(args: argparse.Namespace) -> int:
    from mpmkit import identification as ident

    if (args.data is None) == (args.plant is None):
        raise SettingsError("give step-test data or --plant nonlinear-mill, one of them")
    inputs = (args.data, args.model)
    _output(args.out, args, "--out", (".toml",), *inputs)
    _output(args.report, args, "--report", (".json",), *inputs)
    _output(args.plot, args, "--plot", _PLOT_SUFFIXES, *inputs)
    spec = None if args.model is None else mpmkit.models.load_model(args.model)
    if args.plant is not None:
        mpmkit.simulation.plant_model(args.plant)  # a plant the tool has
        record = ident.step_tests(template=None if spec is None else spec.model)
    else:
        record = mpmkit.read_record(
            args.data,
            model=None if spec is None else spec.model,
            columns=_columns(args.column),
            default_columns=spec.columns if spec else None,
            time_column=args.time_column,
        )
    delays = _measurement_delays(args.measurement_delay, record.model)
    if args.plant is not None:  # the circuit's analysers, unless said otherwise per CV
        delays = {**ident.MEASUREMENT_DELAYS, **delays}
    idn = ident.identify(record, measurement_delays=delays, parts=args.parts)
    if args.plant is not None:
        text = ident.mill_2013_file(idn)
    else:
        forms = None if spec is None else spec.forms
        mpc = None if spec is None else spec.mpc
        text = mpmkit.models.model_to_toml(idn.model, mpc=mpc, forms=forms)
    print(_identification_table(idn))
    path = write_text_atomic(args.out, text, force=args.force)
    print(f"wrote {path}")
    if args.report:
        report = {"command": "mpmkit " + " ".join(sys.argv[1:]), **idn.to_dict()}
        path = write_text_atomic(args.report, json.dumps(report, indent=2) + "\n", args.force)
        print(f"wrote {path}")
    if args.plot:
        fig = ident.plot_identification(idn)
        fmt = Path(args.plot).suffix[1:]
        path = write_atomic(args.plot, lambda tmp: fig.savefig(tmp, dpi=100, format=fmt),
                            args.force)  # fmt: skip
        print(f"wrote {path}")
    return 0


def _identification_table(idn) -> str:
    """The identified elements with their 95 % intervals, and each row's fit."""
    u = idn.model.time_unit
    lines = [
        f"{'channel':10} {'form':22} {'K or k':>12} {'95 % interval':>22} {'τ [' + u + ']':>10}"
        f" {'θ [' + u + ']':>9}  95 % interval of θ [{u}]"
    ]
    for c in idn.channels:
        e = c.element
        K = e.k if e.alpha == 0 else e.static_gain
        tau = "-" if e.alpha == 0 else f"{e.time_constant:10.4g}"
        lo, hi = c.theta_interval
        k_lo, k_hi = c.gain_interval
        lines.append(
            f"{c.output + '/' + c.input:10} {c.form:22} {K:12.4g} "
            f"{f'[{k_lo:.4g}, {k_hi:.4g}]':>22} {tau:>10} {e.theta:9.4f}  [{lo:.4f}, {hi:.4f}]"
        )
    for r in idn.rows:
        lines.append(
            f"row {r['output']}: residual σ {r['residual_sigma']:.3g} {r['unit']}, "
            f"R² {r['r_squared']:.4f}, Ljung–Box p {r['ljung_box_p']:.2g}"
        )
    return "\n".join(lines)


def _cmd_campaign(args: argparse.Namespace) -> int:
    from mpmkit.campaign import (
        CampaignIncomplete,
        CampaignInterrupted,
        campaign_summary,
        report_file,
        run_campaign,
    )

    if args.campaign_command == "report":
        _output(args.html, args, "--html", (".html", ".htm"), args.file)
        rep = report_file(args.file)
        print(rep.as_text())
        if args.html:
            print(f"wrote {write_text_atomic(args.html, rep.as_html(), force=args.force)}")
        return 0
    if args.cases is None or args.out is None:
        raise SettingsError("mpmkit campaign needs --cases N and --out FILE.parquet")
    try:
        hours = [float(h) for h in args.hours.split(",")]
    except ValueError:
        raise SettingsError(f"--hours {args.hours!r}: expected H[,H…]") from None
    noise = _sigmas(args.noise, "--noise") if args.noise not in ("", "none") else None
    model = None
    if args.model is not None and args.model != "mill":  # the mill: its eq. 18 draw
        model = mpmkit.models.load_model(args.model).tuned_model()
    if args.spread is not None and model is None:
        raise SettingsError("--spread applies to a campaign over --model FILE only")
    spread = {} if args.spread is None else {"spread": args.spread}
    try:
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
            retry_failed=args.retry_failed,
            force=args.force,
            plant=args.plant,
            excitation=args.excitation,
            model=model,
            **spread,
        )
    except CampaignInterrupted as exc:
        print(f"mpmkit: {exc}", file=sys.stderr)
        return 130
    except CampaignIncomplete as exc:  # the infrastructure failed, not the input
        print(f"mpmkit: {exc}", file=sys.stderr)
        return 3
    print(campaign_summary(df).replace(" cases ", f" cases in {args.out} ", 1))
    failed = int(df.loc[df["error"].notna(), "key"].nunique()) if not df.empty else 0
    if failed:
        print(
            f"{failed} case(s) failed; their errors are in the file. Rerun with "
            "--retry-failed to run them again",
            file=sys.stderr,
        )
        return 1
    return 0


def _cmd_model_show(args: argparse.Namespace) -> int:
    spec = mpmkit.models.load_model(args.name)
    _tuning(spec)  # a bad [mpc] is reported, not copied into a template
    defaults = mpmkit.MPCTuning().to_dict()
    mpc = spec.mpc or {k: defaults[k] for k in ("horizon", "control_horizon")}
    text = mpmkit.models.model_to_toml(spec.model, mpc, spec.columns, spec.forms)
    sys.stdout.write(text)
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
    inputs = (args.model, args.scenario, args.excitation)
    _output(args.out, args, "--out", (".toml",), *inputs)
    _output(args.schedule, args, "--schedule", (".csv",), *inputs)
    if args.json != "-":
        _output(args.json, args, "--json", (".json",), *inputs)
    _output(args.plot, args, "--plot", _PLOT_SUFFIXES, *inputs)
    mpmkit.simulation.check_seed(args.seed)
    noise = _sigmas(args.noise, "--noise")
    quiet = [v.name for v in model.outputs if not noise.get(v.name)]
    if quiet:
        _warn(
            [
                f"no --noise σ for {', '.join(quiet)}: a noise-free CV would decide its rows "
                "at once, so they are left out of the prediction; give their σ"
            ]
        )
    scenario = mpmkit.simulation.check_scenario_file(args.scenario, model)
    tuning = _tuning(spec)
    duration = mpmkit.models.convert_time(hours, "h", model.time_unit)

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    say(f"closed loop of {model.name} around plant {scenario.name!r}, {hours:g} h")
    cli = mpmkit.design.ClosedLoopInformation(model, scenario, tuning, noise, duration, args.seed)
    paper = cli.predict(mpmkit.design.paper_dither(model, cli.noise), hours)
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
        if other.decidable < paper.decidable:
            _warn(
                [
                    f"the designed excitation decides fewer verdicts ({other.decidable}) "
                    f"than the baseline dither ({paper.decidable}) in {hours:g} h: "
                    "within these budgets the baseline is the better test; widen "
                    "--cv-budget/--move-budget or test longer"
                ]
            )
    text = sys.stderr if args.json == "-" else sys.stdout  # stdout carries the JSON then
    print(mpmkit.design.comparison_text(model, paper, other, unreachable), file=text)
    if not args.excitation:
        print(file=text)
        print(recipe.to_toml(), end="", file=text)
    _design_outputs(args, model, recipe, paper, other, round(duration / model.sample_time), say)
    return 0


def _design_outputs(args, model, recipe, paper, other, n: int, say) -> None:
    """What `mpmkit design` writes: the recipe, its schedule of ``n`` samples, the JSON of
    both predictions (``-``: standard output) and the figure, each checked beforehand."""
    if args.out:
        write_text_atomic(args.out, recipe.to_toml(), force=args.force)
        say(f"recipe: {args.out}")
    if args.schedule:
        recipe.schedule(model, n, args.seed).write_csv(args.schedule, force=args.force)
        say(f"set-point offsets: {args.schedule}")
    if args.json:
        doc = {"paper_dither": paper.to_dict(), "excitation": other.to_dict()}
        text = json.dumps(doc, indent=2, default=float)
        if args.json == "-":
            sys.stdout.write(text + "\n")
        else:
            write_text_atomic(args.json, text, args.force)
            say(f"predictions: {args.json}")
    if args.plot:
        fig = mpmkit.design.plot_prediction(model, paper, other)
        fmt = Path(args.plot).suffix.lstrip(".").lower()
        write_atomic(args.plot, lambda tmp: fig.savefig(tmp, dpi=110, format=fmt), args.force)
        say(f"figure: {args.plot}")


def _reproduce_nonlinear(args: argparse.Namespace, say) -> int:
    from mpmkit.report import nonlinear_study

    study = nonlinear_study(
        args.out or "results-nonlinear",
        seed=args.seed,
        excitation=args.excitation or "prbs",
        progress=say,
    )
    print(study.as_text())
    print()
    print(f"nonlinear case study done in {study.timings['total']:.1f} s")
    print(f"report: {study.report}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from mpmkit.report import reproduce

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    if args.case == "nonlinear":
        return _reproduce_nonlinear(args, say)
    if args.excitation is not None:
        raise SettingsError("--excitation is for --case nonlinear (the paper's case is fixed)")
    out = args.out or "results"
    case = reproduce(out, seed=args.seed, progress=say, show_bars=sys.stderr.isatty())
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
    "identify": _cmd_identify,
    "monitor": _cmd_monitor,
    "model show": _cmd_model_show,
    "reproduce": _cmd_reproduce,
    "design": _cmd_design,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; bad input prints one line naming the problem and returns 2."""
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            # the package's own warnings as one line each, as the commands print theirs
            # (not Python's file:line form with the source line under it)
            default_show = warnings.showwarning

            def show(message, category, filename, lineno, file=None, line=None):
                if category.__module__.startswith("mpmkit"):
                    _warn([message])
                else:
                    default_show(message, category, filename, lineno, file, line)

            warnings.showwarning = show
            return _COMMANDS[args.command](args)
    except MpmkitError as exc:
        flag = _FLAGS.get(exc.parameter or "")
        print(f"mpmkit: error: {flag + ': ' if flag else ''}{exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader (`| head`) stopped reading: nothing is wrong, say nothing more
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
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
