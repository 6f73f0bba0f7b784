"""Transfer-function models with delays, their discretisation, and the mill case study."""

from mpmkit.models._element import DiscreteElement, Element
from mpmkit.models._file import BUILTIN_MODELS, ModelSpec, load_model, model_to_toml
from mpmkit.models._matrix import StateSpace, TransferMatrix
from mpmkit.models._mill import MILL_SAMPLE_TIME, mill
from mpmkit.models._process import ProcessModel, Variable, model_from_dict, model_to_dict

__all__ = [
    "BUILTIN_MODELS",
    "MILL_SAMPLE_TIME",
    "DiscreteElement",
    "Element",
    "ModelSpec",
    "ProcessModel",
    "StateSpace",
    "TransferMatrix",
    "Variable",
    "load_model",
    "mill",
    "model_from_dict",
    "model_to_dict",
    "model_to_toml",
]
