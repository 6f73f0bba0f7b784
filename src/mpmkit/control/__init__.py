"""Constrained linear MPC on a warm-started QP solver (daqp), its fused closed loop, and
whether a tuning suits a model's dynamics (`check_tuning`)."""

from mpmkit.control._check import (
    ChannelTiming,
    Finding,
    TuningCheck,
    channel_timings,
    check_tuning,
)
from mpmkit.control._file import model_tuning
from mpmkit.control._loop import ClosedLoop, LoopResult
from mpmkit.control._mpc import MPC, MPCTuning, QPSolution

__all__ = [
    "MPC",
    "ChannelTiming",
    "ClosedLoop",
    "Finding",
    "LoopResult",
    "MPCTuning",
    "QPSolution",
    "TuningCheck",
    "channel_timings",
    "check_tuning",
    "model_tuning",
]
