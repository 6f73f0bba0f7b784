"""mpmkit: model-plant mismatch detection for MPC from closed-loop operating data.

The public names below are imported on first use (`mpmkit._lazy`): ``import mpmkit`` loads
no numerical library, and each layer (models → control → simulation → detection → report)
is imported when it is first reached.
"""

from mpmkit._lazy import attach as _attach

_getattr, _dir, _names = _attach(
    __name__,
    {
        ".control": ("MPC", "MPCTuning"),
        ".data": ("Record", "read_record"),
        ".diagnosis": ("Diagnosis", "Question", "diagnose"),
        ".errors": (
            "DataError",
            "ModelError",
            "MpmkitError",
            "ScenarioError",
            "SettingsError",
            "SolverError",
        ),
        ".cases": ("load_scenario", "simulate"),
        ".cases.mill": ("mill",),
        ".models": ("Element", "ProcessModel", "TransferMatrix", "Variable"),
        ".simulation": ("Disturbance", "Excitation", "Scenario"),
    },
    subpackages=(
        "campaign",
        "cases",
        "control",
        "data",
        "design",
        "detection",
        "diagnosis",
        "errors",
        "files",
        "identification",
        "limits",
        "models",
        "monitoring",
        "plants",
        "report",
        "simulation",
    ),
)
__all__ = [*_names, "__version__"]


def __getattr__(name: str) -> object:
    if name == "__version__":  # read from the installed metadata (slow) only when asked
        from importlib.metadata import version

        globals()["__version__"] = version(__name__)
        return globals()["__version__"]
    return _getattr(name)


def __dir__() -> list[str]:
    return sorted({*_dir(), "__version__"})  # _dir: the module's globals and lazy names
