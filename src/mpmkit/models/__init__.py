"""Transfer-function models with delays, their discretisation, units of time, the mill
case study (`mpmkit.models._mill`: model, experiment defaults, paper scenario, eq. 18) and
the Wood–Berry column (`mpmkit.models._wood_berry`)."""

from mpmkit.models._element import DiscreteElement, DiscreteSum, Element, SumElement
from mpmkit.models._file import (
    BUILTIN_MODELS,
    MILL_2013_FILE,
    ModelSpec,
    load_model,
    mill_2013,
    model_to_toml,
)
from mpmkit.models._interop import from_control, to_control, to_control_ss
from mpmkit.models._matrix import StateSpace, TransferMatrix
from mpmkit.models._mill import (
    DEFAULT_SAMPLES,
    MILL_DEFAULT_HOURS,
    MILL_DITHER,
    MILL_EXPERIMENT,
    MILL_SAMPLE_TIME,
    PAPER_DESCRIPTION,
    PAPER_MISMATCH,
    UNCERTAINTY,
    mill,
)
from mpmkit.models._process import (
    ExperimentDefaults,
    ProcessModel,
    Variable,
    model_differences,
    model_from_dict,
    model_to_dict,
)
from mpmkit.models._toml import TomlSource, load_builtin_or_file, toml_line
from mpmkit.models._units import TIME_UNITS, convert_time, parse_duration
from mpmkit.models._wood_berry import (
    WOOD_BERRY_DESCRIPTION,
    WOOD_BERRY_DITHER,
    WOOD_BERRY_DRIFT,
    WOOD_BERRY_EXPERIMENT,
    WOOD_BERRY_MPC,
    WOOD_BERRY_SAMPLE_TIME,
    wood_berry,
)

__all__ = [
    "BUILTIN_MODELS",
    "DEFAULT_SAMPLES",
    "MILL_2013_FILE",
    "MILL_DEFAULT_HOURS",
    "MILL_DITHER",
    "MILL_EXPERIMENT",
    "MILL_SAMPLE_TIME",
    "PAPER_DESCRIPTION",
    "PAPER_MISMATCH",
    "TIME_UNITS",
    "UNCERTAINTY",
    "WOOD_BERRY_DESCRIPTION",
    "WOOD_BERRY_DITHER",
    "WOOD_BERRY_DRIFT",
    "WOOD_BERRY_EXPERIMENT",
    "WOOD_BERRY_MPC",
    "WOOD_BERRY_SAMPLE_TIME",
    "DiscreteElement",
    "DiscreteSum",
    "Element",
    "ExperimentDefaults",
    "ModelSpec",
    "ProcessModel",
    "StateSpace",
    "SumElement",
    "TomlSource",
    "TransferMatrix",
    "Variable",
    "convert_time",
    "from_control",
    "load_builtin_or_file",
    "load_model",
    "mill",
    "mill_2013",
    "model_differences",
    "model_from_dict",
    "model_to_dict",
    "model_to_toml",
    "parse_duration",
    "to_control",
    "to_control_ss",
    "toml_line",
    "wood_berry",
]
