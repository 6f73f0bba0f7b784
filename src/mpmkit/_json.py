"""JSON-ready values: numpy scalars and arrays to Python, NaN and ±inf to None.

Every result's ``to_dict`` and every JSON file the package writes go through these, so a
value that is not a finite number is ``null`` in JSON everywhere (JSON has no NaN).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

__all__ = ["dumps", "finite", "jsonable"]


def finite(v: float) -> float | None:
    """``v`` as a Python float, or None when it is NaN or infinite.

    Returns
    -------
    float or None

    Examples
    --------
    >>> finite(2), finite(float("nan")), finite(-math.inf)
    (2.0, None, None)
    """
    return float(v) if math.isfinite(v) else None


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy arrays and scalars as Python lists and numbers, tuples as lists,
    and non-finite floats as None, recursively through dicts and sequences.

    Returns
    -------
    object
        What `json.dumps` writes as standard JSON (with ``allow_nan=False``).

    Examples
    --------
    >>> import numpy as np
    >>> jsonable({"a": np.array([1.5, np.nan]), "b": (np.int64(3), np.True_)})
    {'a': [1.5, None], 'b': [3, True]}
    """
    if isinstance(obj, Mapping):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if hasattr(obj, "tolist") and hasattr(obj, "dtype"):  # numpy arrays and scalars
        return jsonable(obj.tolist())
    if isinstance(obj, float):
        return finite(obj)
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """`json.dumps` of `jsonable` ``(obj)``: standard JSON, never ``NaN``.

    Returns
    -------
    str

    Examples
    --------
    >>> dumps({"x": float("inf"), "y": [1, 2.5]})
    '{"x": null, "y": [1, 2.5]}'
    """
    return json.dumps(jsonable(obj), allow_nan=False, **kwargs)
