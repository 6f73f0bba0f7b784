"""Constrained linear MPC on a warm-started QP solver (daqp), and its fused closed loop."""

from mpmkit.control._file import model_tuning
from mpmkit.control._loop import ClosedLoop, LoopResult
from mpmkit.control._mpc import MPC, MPCTuning, QPSolution

__all__ = ["MPC", "ClosedLoop", "LoopResult", "MPCTuning", "QPSolution", "model_tuning"]
