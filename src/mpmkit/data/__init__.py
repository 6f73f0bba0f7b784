"""Recorded closed-loop data: the record object and its CSV / Parquet files."""

from mpmkit.data._record import Record, read_record

__all__ = ["Record", "read_record"]
