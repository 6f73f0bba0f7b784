"""Exception hierarchy of mpmkit.

Every error raised on bad input is one of these, and its message names the problem
(file, line, column, key or value), so the CLI can print it and exit non-zero without a
traceback.
"""

from __future__ import annotations

__all__ = [
    "DataError",
    "ModelError",
    "MpmkitError",
    "NoDataYet",
    "ScenarioError",
    "SettingsError",
    "SolverError",
]


class MpmkitError(Exception):
    """Base class of every error mpmkit raises on purpose.

    ``parameter`` (optional) names the library parameter at fault, so a front end can name
    its own spelling of it (the CLI adds the flag); the message itself names the parameter.

    Examples
    --------
    >>> err = MpmkitError("confidence=1.5 must lie in [0.5, 1)", parameter="confidence")
    >>> err.parameter, isinstance(SettingsError("x"), MpmkitError)
    ('confidence', True)
    """

    def __init__(self, *args: object, parameter: str | None = None) -> None:
        super().__init__(*args)
        self.parameter = parameter


class ModelError(MpmkitError, ValueError):
    """A model (element, matrix or model file) has invalid values or structure.

    Examples
    --------
    >>> from mpmkit.models import Element
    >>> Element(k=1.0, alpha=1.0, theta=-1.0)
    Traceback (most recent call last):
    ...
    mpmkit.errors.ModelError: theta=-1.0 must be >= 0 (a delay cannot be negative)
    """


class ScenarioError(MpmkitError, ValueError):
    """A mismatch scenario (built-in name or TOML file) is invalid.

    Examples
    --------
    >>> issubclass(ScenarioError, ValueError)
    True
    """


class DataError(MpmkitError, ValueError):
    """Recorded data (a CSV or Parquet file) cannot be used as asked.

    Examples
    --------
    >>> try:
    ...     raise DataError("run.csv:12: column PSE: 'Bad' is not a number")
    ... except ValueError as err:
    ...     print(err)
    run.csv:12: column PSE: 'Bad' is not a number
    """


class NoDataYet(DataError):
    """A data file holds no data yet (it is empty, or has no data row or fewer than two
    rows): a file being written may still become one, so a follower waits for it.

    Examples
    --------
    >>> isinstance(NoDataYet("d.csv: file is empty"), DataError)
    True
    """


class SettingsError(MpmkitError, ValueError):
    """A setting (a parameter of an estimator, a simulation or a report) is out of range.

    The message names the parameter as the library calls it; the CLI adds the flag.

    Examples
    --------
    >>> SettingsError("hours=-1 must be positive", parameter="hours").parameter
    'hours'
    """


class SolverError(MpmkitError, RuntimeError):
    """The QP solver failed; the message carries its exit flag and the control step.

    Examples
    --------
    >>> issubclass(SolverError, RuntimeError) and issubclass(SolverError, MpmkitError)
    True
    """
