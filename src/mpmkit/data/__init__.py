"""Recorded closed-loop data: the record object, its CSV / Parquet files, historian tables,
database tables and queries.

Layering inside: `_record` (the `Record`) ← `_historian` (a table to a `Record`) ← `_files`
(reading files) ← `_sql` (reading a database); no module imports one to its right.
"""

from mpmkit.data._files import read_record
from mpmkit.data._historian import DataWarning
from mpmkit.data._record import Record
from mpmkit.data._sql import SqlSource, read_sql, read_sql_since
from mpmkit.models import TIME_UNITS

__all__ = [
    "TIME_UNITS",
    "DataWarning",
    "Record",
    "SqlSource",
    "read_record",
    "read_sql",
    "read_sql_since",
]
