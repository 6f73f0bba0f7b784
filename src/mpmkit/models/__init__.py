"""Transfer-function models with delays, their discretisation, units of time, model files,
the mill case study (`mill`: model, experiment defaults, the paper's scenario of eq. 18)
and the Wood–Berry column (`wood_berry`).

Names are imported on first use (`mpmkit._lazy`): `TIME_UNITS` loads no NumPy.
"""

from mpmkit._lazy import attach as _attach

__getattr__, __dir__, __all__ = _attach(
    __name__,
    {
        "._element": (
            "DiscreteElement",
            "DiscreteSum",
            "Element",
            "SumElement",
        ),
        "._file": (
            "BUILTIN_MODELS",
            "MILL_2013_FILE",
            "ModelSpec",
            "load_model",
            "mill_2013",
            "model_to_toml",
        ),
        "._interop": (
            "from_control",
            "to_control",
            "to_control_ss",
        ),
        "._matrix": (
            "StateSpace",
            "TransferMatrix",
        ),
        "._mill": (
            "MILL_DITHER",
            "MILL_EXPERIMENT",
            "MILL_SAMPLE_TIME",
            "PAPER_DESCRIPTION",
            "PAPER_MISMATCH",
            "UNCERTAINTY",
            "mill",
        ),
        "._process": (
            "ExperimentDefaults",
            "ProcessModel",
            "Variable",
            "model_differences",
            "model_from_dict",
            "model_to_dict",
        ),
        "._toml": (
            "TomlSource",
            "dump_toml",
            "load_builtin_or_file",
            "toml_line",
        ),
        "._units": (
            "TIME_UNITS",
            "convert_time",
            "duration_text",
            "parse_duration",
        ),
        "._wood_berry": (
            "WOOD_BERRY_DESCRIPTION",
            "WOOD_BERRY_DITHER",
            "WOOD_BERRY_DRIFT",
            "WOOD_BERRY_EXPERIMENT",
            "WOOD_BERRY_MPC",
            "WOOD_BERRY_SAMPLE_TIME",
            "wood_berry",
        ),
    },
)
