"""What every step of reading a historian's table shares: its warning class, how its
rows are named in messages, how it is read (`HistorianSettings`) and where it came from
(`TableSource`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from mpmkit.data._record import SETPOINT_SUFFIX

__all__ = ["DataWarning", "HistorianSettings", "RowLabels", "TableSource"]


class DataWarning(UserWarning):
    """Data that were used with a change: gaps split, rows dropped, resampled.

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(record=True) as said:
    ...     warnings.simplefilter("always")
    ...     warnings.warn("2 rows dropped", DataWarning)
    >>> said[0].category.__name__
    'DataWarning'
    """


@dataclass(frozen=True)
class RowLabels:
    """How the file numbers data row k (0-based): ``line N`` of a CSV, counting the
    header and the metadata line (``first_line``: the line of row 0), else ``row N``.

    Examples
    --------
    >>> RowLabels()(0), RowLabels(first_line=3)(0)
    ('row 1', 'line 3')
    """

    first_line: int | None = None
    #: the CSV itself: blank lines, which the reader skips, are counted (only when a
    #: message needs a line, so a clean file is never read twice)
    path: object = None

    def __call__(self, k: int) -> str:
        k = int(k)
        if not self.first_line:
            return f"row {k + 1}"
        if self.path is None:
            return f"line {self.first_line + k}"
        with open(self.path, encoding="utf-8-sig", errors="replace") as fh:
            seen = -1
            for n, text in enumerate(fh, start=1):
                if n >= self.first_line and text.strip():
                    seen += 1
                    if seen == k:
                        return f"line {n}"
        return f"line {self.first_line + k}"


@dataclass(frozen=True)
class HistorianSettings:
    """How to read a historian's table: which tag is which variable, and its time axis.

    Parameters
    ----------
    columns : dict
        Map from the file's tag names to the model's variable names (``<CV>_SP`` for
        set-points).
    time_column : str
        Column holding time: timestamps, or numbers in ``time_unit``.
    time_unit : str, optional
        Unit of a numeric time column (``s``, ``min``, ``h``, ``d``); default the model's.
    tolerance : float
        Relative tolerance on the sample interval.
    missing : tuple of str
        Texts a historian writes into a cell it has no value for (``Bad``): gaps.

    Examples
    --------
    >>> HistorianSettings({"FIC-101.PV": "CFF"}, time_unit="s").time_column
    'time'
    """

    columns: dict[str, str] = field(default_factory=dict)
    time_column: str = "time"
    time_unit: str | None = None
    tolerance: float = 0.01
    missing: tuple[str, ...] = ()


@dataclass(frozen=True)
class TableSource:
    """Where a table came from, for messages: its name, how it numbers its rows, its
    header (named when columns are missing) and a default map's tags it lacks (model
    name → tag).

    Examples
    --------
    >>> TableSource("plant.csv", RowLabels(first_line=2)).row(0)
    'line 2'
    """

    where: str
    row: RowLabels = field(default_factory=RowLabels)
    header: list[str] | None = None
    unmapped: dict[str, str] | None = None


def _listed(names, most: int = 8) -> str:
    names = [str(c) for c in names]
    more = f" and {len(names) - most} more" if len(names) > most else ""
    return ", ".join(names[:most]) + more


def _variable(model, column: str):
    """The model variable a column (or its set-point) names, or None."""
    name = column.removesuffix(SETPOINT_SUFFIX)
    for v in (*model.inputs, *model.outputs):
        if v.name == name:
            return v
    return None
