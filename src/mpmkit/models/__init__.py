"""Transfer-function models with delays, their discretisation, and the mill case study."""

from mpmkit.models._element import DiscreteElement, Element
from mpmkit.models._matrix import StateSpace, TransferMatrix
from mpmkit.models._mill import MILL_SAMPLE_TIME, mill
from mpmkit.models._process import ProcessModel, Variable, model_from_dict, model_to_dict

__all__ = [
    "MILL_SAMPLE_TIME",
    "DiscreteElement",
    "Element",
    "ProcessModel",
    "StateSpace",
    "TransferMatrix",
    "Variable",
    "mill",
    "model_from_dict",
    "model_to_dict",
]
