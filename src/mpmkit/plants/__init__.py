"""Plants that are not the controller's model: the nonlinear grinding circuit.

`Mill2013` is the le Roux et al. (2013) run-of-mine ore milling circuit (mill, sump and
hydrocyclone), written from the equations in the project's notes. It is the physical plant
behind the paper's linear model; the MPC still runs on a transfer-function model.
`MillPlant` samples it as the MPC sees it; a `PhysicalScenario` changes its ore, feed or
liners over time.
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
from mpmkit.plants._physical import (
    BUILTIN_PHYSICAL,
    PHYSICAL_PARAMETERS,
    PhysicalChange,
    PhysicalScenario,
    load_physical,
)

#: Plants the simulator runs besides a model with a mismatch, by the name a user types.
PHYSICAL_PLANTS = {"nonlinear-mill": MillPlant}


def _mill_2013():
    from mpmkit.models import mill_2013

    return mill_2013()


#: The controller's model of each plant when a run gives none (the identified ``mill-2013``).
PLANT_MODELS = {"nonlinear-mill": _mill_2013}

__all__ = [
    "BUILTIN_PHYSICAL",
    "MILL2013_INPUTS",
    "MILL2013_STATES",
    "MILL_PLANT_INPUTS",
    "MILL_PLANT_OUTPUTS",
    "MIW_PER_MFO",
    "PHYSICAL_PARAMETERS",
    "PHYSICAL_PLANTS",
    "PLANT_MODELS",
    "SURVEY3",
    "Mill2013",
    "Mill2013Parameters",
    "MillPlant",
    "PhysicalChange",
    "PhysicalScenario",
    "SteadyState",
    "load_physical",
]
