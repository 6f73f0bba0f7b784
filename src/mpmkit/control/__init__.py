"""Constrained linear MPC on a warm-started QP solver (daqp)."""

from mpmkit.control._mpc import MPC, MPCTuning, QPSolution

__all__ = ["MPC", "MPCTuning", "QPSolution"]
