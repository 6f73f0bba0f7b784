"""Recorded closed-loop data: the record object and its CSV / Parquet files."""

from mpmkit.data._historian import TIME_UNITS, DataWarning
from mpmkit.data._record import Record, read_record

__all__ = ["TIME_UNITS", "DataWarning", "Record", "read_record"]
