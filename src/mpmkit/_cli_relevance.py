"""The command line's control-relevance options: the question a diagnosis answers
(``--tolerance``, ``--performance-loss``, the operating profile) and ``mpmkit tolerances``."""

from __future__ import annotations

import argparse

__all__ = ["add_alarm_cost", "add_question", "add_tolerances", "profile_of"]


def _share(text: str) -> float:
    """A performance loss: ``0.1`` or ``10%``."""
    t = text.strip()
    try:
        v = float(t[:-1]) / 100.0 if t.endswith("%") else float(t)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a share: give 0.1 or 10% for +10 % of the MPC's cost"
        ) from None
    if not 0 < v < 100:
        raise argparse.ArgumentTypeError(f"{text!r}: the performance loss must be > 0")
    return v


def add_question(parser) -> None:
    """``--tolerance``, ``--performance-loss`` and the profile options of a diagnosis."""
    parser.add_argument(
        "--tolerance",
        default="control",
        choices=("control", "strict"),
        help="control (default): judge gain, dynamics and delay against each channel's "
        "band at which the MPC's cost rises by --performance-loss, and say what each "
        "mismatch costs; strict: the paper's ±5 %% gain and time constant, ±0.3 sample delay",
    )
    parser.add_argument(
        "--band",
        action="append",
        default=[],
        metavar="OUT/IN:KEY=LOW..HIGH,...",
        help="your own band for one channel (repeatable; replaces what it names, after the "
        "model file's [[tolerance]]): gain, time_constant (ratios), delay (samples), "
        "plant_pole=MAX; e.g. PSE/CFF:gain=0.8..1.3,delay=-1..2",
    )
    _add_profile(parser)


def add_alarm_cost(parser) -> None:
    """``--alarm-on`` and the cost options of a monitor's alarms."""
    parser.add_argument(
        "--alarm-on",
        default="any",
        choices=("any", "matters"),
        help="any (default): every confirmed change is an alarm, with what it costs the "
        "MPC; matters: only a change whose cost's 95 %% interval lies beyond "
        "--performance-loss (the others are listed, not raised)",
    )
    _add_profile(parser)


def _add_profile(parser) -> None:
    parser.add_argument(
        "--performance-loss",
        type=_share,
        default=None,
        metavar="SHARE",
        help="the rise of the MPC's own cost that matters: 0.1 or 10%% (default: 10%%)",
    )
    parser.add_argument(
        "--setpoint-std",
        default=None,
        metavar="CV=SIGMA,...",
        help="operating profile: σ of each CV's set-point changes, model units (default: "
        "5 %% of each CV's range)",
    )
    parser.add_argument(
        "--setpoint-hold",
        type=float,
        default=None,
        metavar="SAMPLES",
        help="operating profile: mean time a set-point holds, samples (default: five "
        "prediction horizons)",
    )


def add_tolerances(sub) -> None:
    """``mpmkit tolerances --model M``: the control-relevant bands of a model, no data."""
    tol = sub.add_parser(
        "tolerances",
        help="the control-relevant tolerance band of every channel of a model (no data)",
    )
    tol.add_argument(
        "--model",
        default="mill",
        help="built-in model or a model file; its [mpc] tunes the controller (default: mill)",
    )
    _add_profile(tol)
    tol.add_argument("--json", default=None, help="write the table as JSON here")
    tol.add_argument("--force", action="store_true", help="overwrite the JSON file")
    tol.add_argument(
        "--no-cache", action="store_true", help="compute afresh (do not read or write the cache)"
    )
    tol.set_defaults(command="tolerances")


def profile_of(args):
    """The operating profile of the parsed options (None: the defaults)."""
    if args.setpoint_std is None and args.setpoint_hold is None:
        return None
    from mpmkit.relevance import OperatingProfile
    from mpmkit.simulation import parse_sigmas

    std = None if args.setpoint_std is None else parse_sigmas(args.setpoint_std, "--setpoint-std")
    return OperatingProfile(setpoint_std=std, hold=args.setpoint_hold)
