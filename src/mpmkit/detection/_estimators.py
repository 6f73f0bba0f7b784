"""The PMR estimators' names, light to import (the command line lists them in its help)."""

from __future__ import annotations

from typing import Literal, get_args

__all__ = ["DEFAULT_ESTIMATOR", "ESTIMATORS", "Estimator"]

Estimator = Literal["time", "spectral", "auto", "direct", "setpoint"]
#: The estimator names `PMRSettings` accepts (``auto`` is the older name of ``spectral``).
ESTIMATORS: tuple[str, ...] = get_args(Estimator)
#: The prediction-error fit in the time domain (`mpmkit.detection.timedomain`).
DEFAULT_ESTIMATOR: Estimator = "time"
