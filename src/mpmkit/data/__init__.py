"""Recorded closed-loop data: the record object, its CSV / Parquet files, historian tables.

Layering inside: `_record` (the `Record`) ← `_historian` (a table to a `Record`) ← `_files`
(reading files); no module imports one to its right.
"""

from mpmkit.data._files import read_record
from mpmkit.data._historian import DataWarning
from mpmkit.data._record import Record
from mpmkit.models import TIME_UNITS

__all__ = ["TIME_UNITS", "DataWarning", "Record", "read_record"]
