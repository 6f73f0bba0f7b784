"""mpmkit: model-plant mismatch detection for MPC from closed-loop operating data."""

from importlib.metadata import version as _version

from mpmkit.control import MPC, MPCTuning
from mpmkit.data import Record, read_record
from mpmkit.errors import (
    DataError,
    ModelError,
    MpmkitError,
    ScenarioError,
    SettingsError,
    SolverError,
)
from mpmkit.models import Element, ProcessModel, TransferMatrix, Variable, mill
from mpmkit.simulation import Disturbance, Excitation, Scenario, load_scenario, simulate

__version__ = _version("mpmkit")

__all__ = [
    "MPC",
    "DataError",
    "Disturbance",
    "Element",
    "Excitation",
    "MPCTuning",
    "ModelError",
    "MpmkitError",
    "ProcessModel",
    "Record",
    "Scenario",
    "ScenarioError",
    "SettingsError",
    "SolverError",
    "TransferMatrix",
    "Variable",
    "__version__",
    "load_scenario",
    "mill",
    "read_record",
    "simulate",
]
