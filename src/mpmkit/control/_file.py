"""A model file's ``[mpc]`` table as the controller's tuning."""

from __future__ import annotations

from mpmkit.control._mpc import MPCTuning
from mpmkit.errors import ModelError, SettingsError
from mpmkit.models import ModelSpec

__all__ = ["model_tuning"]


def model_tuning(spec: ModelSpec) -> MPCTuning:
    """A model file's ``[mpc]`` table as tuning; errors name the file, line and key.

    Returns
    -------
    MPCTuning
        The controller settings the file gives (the defaults where it gives none).

    Examples
    --------
    >>> from mpmkit.models import load_model
    >>> model_tuning(load_model("wood-berry")).horizon
    40
    """
    where = f"{spec.source}: [mpc]"
    tuning = MPCTuning.from_dict(spec.mpc, where=where, lines=spec.mpc_lines)
    try:  # the per-variable lists against the model's sizes, with the file's line
        tuning.weights(spec.model)
        tuning.rate_bounds(spec.model)
    except SettingsError as exc:
        line = spec.mpc_lines.get(exc.parameter or "")
        raise ModelError(
            f"{spec.source}:{line}: [mpc] {exc}" if line else f"{where}: {exc}"
        ) from None
    return tuning
