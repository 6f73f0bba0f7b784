"""Plants that are not the controller's model: the nonlinear grinding circuit.

`Mill2013` is the le Roux et al. (2013) run-of-mine ore milling circuit (mill, sump and
hydrocyclone), written from the equations in the project's notes. It is the physical plant
behind the paper's linear model; the MPC still runs on a transfer-function model.
"""

from mpmkit.plants._mill2013 import (
    MILL2013_INPUTS,
    MILL2013_STATES,
    SURVEY3,
    Mill2013,
    Mill2013Parameters,
    SteadyState,
)
from mpmkit.plants._mill_plant import MILL_PLANT_INPUTS, MILL_PLANT_OUTPUTS, MIW_PER_MFO, MillPlant

__all__ = [
    "MILL2013_INPUTS",
    "MILL2013_STATES",
    "MILL_PLANT_INPUTS",
    "MILL_PLANT_OUTPUTS",
    "MIW_PER_MFO",
    "SURVEY3",
    "Mill2013",
    "Mill2013Parameters",
    "MillPlant",
    "SteadyState",
]
