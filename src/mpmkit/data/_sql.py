"""Reading a record from a database table or query through SQLAlchemy (SQLite, DuckDB,
PostgreSQL, … — any database SQLAlchemy has a dialect and a driver for).

Two layouts:

* ``wide``: one row per time, one column per tag (as a CSV export);
* ``long``: one row per (time, tag, value), the layout historians store; rows of one
  time are one sample (export the historian's sampled or interpolated values: one value
  per tag per interval). A tag without a value at a time is a gap there.

The rows are read in time order in chunks (`CHUNK_ROWS`), each turned into float64
columns at once: memory stays near the record's own size, whatever the table's. The
columns then go through the same checks as a file's (`to_record`): tag map, units, time
axis, gaps, resampling.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd
import pyarrow as pa

from mpmkit.data._files import _merged_columns, _wanted
from mpmkit.data._historian import to_record
from mpmkit.data._record import Record
from mpmkit.data._table import HistorianSettings, RowLabels, TableSource
from mpmkit.errors import DataError, NoDataYet, SettingsError
from mpmkit.models import ProcessModel

__all__ = ["CHUNK_ROWS", "SqlSource", "read_sql", "read_sql_since"]

#: Rows fetched at a time.
CHUNK_ROWS = 100_000


@dataclass(frozen=True)
class SqlSource:
    """Where in a database the record is.

    Parameters
    ----------
    url : str
        SQLAlchemy URL: ``sqlite:///plant.db``, ``postgresql+psycopg://user@host/db``.
    table : str, optional
        The table (or view) to read; or
    query : str, optional
        a SELECT whose rows are the table (its columns named as a table's would be).
    layout : {"wide", "long"}
        A column per tag, or a row per (time, tag, value).
    tag_column, value_column : str
        The long layout's tag and value columns.
    chunk_rows : int
        Rows fetched at a time.

    Examples
    --------
    >>> SqlSource("sqlite:///plant.db", table="mill").where
    'sqlite:///plant.db table mill'
    """

    url: str
    table: str | None = None
    query: str | None = None
    layout: Literal["wide", "long"] = "wide"
    tag_column: str = "tag"
    value_column: str = "value"
    chunk_rows: int = CHUNK_ROWS
    _engine: object = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if (self.table is None) == (self.query is None):
            raise SettingsError(
                f"{self.url}: give a table (--table) or a query (--query), one of them",
                parameter="table",
            )
        if self.layout not in ("wide", "long"):
            raise SettingsError(f"layout {self.layout!r}: wide or long", parameter="layout")

    @property
    def where(self) -> str:
        """The source as messages name it (the URL without its password)."""
        what = f"table {self.table}" if self.table else "query"
        return f"{_hidden(self.url)} {what}"

    def engine(self):
        """The SQLAlchemy engine (made once; a bad URL is a `SettingsError`)."""
        if self._engine is None:
            import sqlalchemy as sa

            try:
                engine = sa.create_engine(self.url)
            except (sa.exc.ArgumentError, sa.exc.NoSuchModuleError, ImportError) as exc:
                raise SettingsError(
                    f"{_hidden(self.url)}: not a database URL SQLAlchemy can open ({exc}); "
                    "e.g. sqlite:///plant.db or postgresql+psycopg://user@host/db",
                    parameter="source",
                ) from None
            object.__setattr__(self, "_engine", engine)
        return self._engine

    def selectable(self) -> str:
        """The FROM part: the table's quoted name, or the query as a subquery."""
        if self.table is not None:
            return _quoter(self, table=True)(self.table)
        return f"({self.query.strip().rstrip(';')}) AS mpmkit_source"


def _hidden(url: str) -> str:
    """``url`` with any password replaced by ``***``."""
    return re.sub(r"(://[^:/@]+:)[^@]*@", r"\1***@", url)


def _quoter(source: SqlSource, table: bool = False):
    """The database's own quoting of a column name (PostgreSQL folds unquoted names to
    lower case: ``S`` must be written ``"S"``; ``FIC-1.PV`` is one name), or of a table
    name (``table``: a dotted one is schema.table)."""
    prep = source.engine().dialect.identifier_preparer

    def quote(name: str) -> str:
        if table:
            return ".".join(prep.quote(part) for part in name.split("."))
        return prep.quote(name)

    return quote


def _run(source: SqlSource, sql: str, params: dict | None = None):
    """Execute ``sql``, streaming; database errors name the source."""
    import sqlalchemy as sa

    try:
        conn = source.engine().connect().execution_options(stream_results=True)
        return conn, conn.execute(sa.text(sql), params or {})
    except sa.exc.SQLAlchemyError as exc:
        first = str(getattr(exc, "orig", exc)).strip().splitlines()[0]
        raise DataError(f"{source.where}: {first}") from None


def _header(source: SqlSource) -> list[str]:
    """The column names of the table or query (no rows read)."""
    if source.table is not None:
        import sqlalchemy as sa

        try:
            names = sa.inspect(source.engine()).get_table_names()
            views = sa.inspect(source.engine()).get_view_names()
        except sa.exc.SQLAlchemyError as exc:
            first = str(getattr(exc, "orig", exc)).strip().splitlines()[0]
            raise DataError(f"{source.where}: {first}") from None
        if source.table not in (*names, *views) and "." not in source.table:
            have = ", ".join(sorted(names)[:12]) or "none"
            raise DataError(f"{source.where}: no such table; the database has: {have}")
    conn, result = _run(source, f"SELECT * FROM {source.selectable()} WHERE 1 = 0")
    with conn:
        try:
            return [str(k) for k in result.keys()]
        finally:
            result.close()  # a server-side cursor (PostgreSQL) is closed, not left to die


def _chunks(result, size: int):
    """The result's rows as DataFrames of at most ``size`` rows."""
    keys = list(result.keys())
    while True:
        rows = result.fetchmany(size)
        if not rows:
            return
        yield pd.DataFrame.from_records(rows, columns=keys)


def _adbc(source: SqlSource):
    """An Arrow-native (ADBC) connection to the same database, for SQLite and PostgreSQL
    when its driver is installed; else None. It reads a column at a time in C: a year of
    10-s data in seconds, where a row-by-row driver takes a minute."""
    from sqlalchemy.engine import make_url

    url = make_url(source.url)
    try:
        if url.get_backend_name() == "sqlite":
            import adbc_driver_sqlite.dbapi as adbc

            return adbc.connect(url.database or ":memory:")
        if url.get_backend_name() == "postgresql":
            import adbc_driver_postgresql.dbapi as adbc

            plain = url.set(drivername="postgresql").render_as_string(hide_password=False)
            return adbc.connect(plain)
    except ImportError:
        return None
    return None


def _frames(source: SqlSource, sql: str, params: dict):
    """The rows of ``sql`` as DataFrames of at most `SqlSource.chunk_rows` rows: Arrow
    batches where an ADBC driver reads the database and no parameter is bound (the bulk
    read), else SQLAlchemy's rows (the polls of a follow, a few rows each)."""
    conn = None if params else _adbc(source)
    if conn is None:
        db, result = _run(source, sql, params)
        with db:
            try:
                yield from _chunks(result, source.chunk_rows)
            finally:
                result.close()
        return
    try:
        cur = conn.cursor()
        if "sqlite" in type(conn).__module__:  # its batches: the chunk size (default 1024)
            cur.adbc_statement.set_options(
                **{"adbc.sqlite.query.batch_rows": str(source.chunk_rows)}
            )
        cur.execute(sql)
        yield from cur.fetch_record_batch()  # Arrow batches: the caller converts them
    except Exception as exc:  # the driver's own errors: said as the database said them
        if not type(exc).__module__.startswith(("adbc", "pyarrow")):
            raise
        first = str(exc).strip().splitlines()[0]
        raise DataError(f"{source.where}: {first}") from None
    finally:
        conn.close()


def _time_column(parts: list) -> pd.Series:
    """One time column of the chunks' times (numbers, timestamps or texts, as read)."""
    if not parts:
        return pd.Series([], dtype=float)
    return pd.concat(parts, ignore_index=True)


def _wide(source: SqlSource, cols: list[str], time_column: str, since) -> pd.DataFrame:
    """The wanted columns in time order, each a float64 column built chunk by chunk."""
    q = _quoter(source)
    order = q(time_column)
    where, params = "", {}
    if since is not None:
        where, params = f" WHERE {order} >= :since", {"since": since}
    sql = f"SELECT {', '.join(map(q, cols))} FROM {source.selectable()}{where}"
    if since is not None:  # a poll: a few rows, in the database's order
        sql += f" ORDER BY {order}"
    times, values, batches = [], {c: [] for c in cols if c != time_column}, []
    for chunk in _frames(source, sql, params):
        if isinstance(chunk, pa.RecordBatch):
            batches.append(chunk)
            continue
        times.append(chunk[time_column])
        for c in values:
            values[c].append(chunk[c])
    if batches:  # Arrow's columns, one at a time into pandas (as a Parquet file is read)
        arrow = pa.Table.from_batches(batches)
        del batches
        table = {}
        for c in cols:
            table[c] = arrow.column(c).to_pandas()
            arrow = arrow.drop_columns([c])
            pa.default_memory_pool().release_unused()
        return _in_time_order(pd.DataFrame(table, copy=False), time_column)
    table = {time_column: _time_column(times)}
    for c, parts in values.items():  # numbers stay numbers; texts are checked by to_record
        table[c] = pd.concat(parts, ignore_index=True) if parts else pd.Series([], dtype=float)
        parts.clear()
    return _in_time_order(pd.DataFrame(table, copy=False), time_column)


def _in_time_order(df: pd.DataFrame, time_column: str) -> pd.DataFrame:
    """``df`` sorted by time as ORDER BY would sort it (stable; a table stored in time
    order, as historians append, is left as it is: a scan without ORDER BY reads SQLite
    in 2.7 s a year where its time index's order takes 4.0 s)."""
    t = df[time_column].to_numpy()
    if len(t) < 2 or bool(np.all(t[1:] >= t[:-1])):
        return df
    return df.sort_values(time_column, kind="stable", ignore_index=True)


def _long(source: SqlSource, tags: list[str], time_column: str, since) -> pd.DataFrame:
    """The long layout pivoted: one row per distinct time (in order), one column per tag."""
    q = _quoter(source)
    t, k, v = q(time_column), q(source.tag_column), q(source.value_column)
    # the tags as SQL string literals (quotes doubled): the bulk read binds no parameter
    marks = ", ".join("'" + str(tag).replace("'", "''") + "'" for tag in tags)
    params: dict = {}
    where = f"{k} IN ({marks})"
    if since is not None:
        where, params["since"] = f"{where} AND {t} >= :since", since
    sql = f"SELECT {t}, {k}, {v} FROM {source.selectable()} WHERE {where} ORDER BY {t}"
    code = {tag: n for n, tag in enumerate(tags)}
    stamps: list = []
    rows, cols, vals = [], [], []
    count, last = 0, None
    for chunk in _frames(source, sql, params):
        if isinstance(chunk, pa.RecordBatch):
            chunk = chunk.to_pandas()
        tt = chunk[time_column].to_numpy()
        new = np.ones(len(tt), dtype=bool)
        if len(tt) > 1:
            new[1:] = tt[1:] != tt[:-1]
        if last is not None and tt[0] == last:
            new[0] = False
        index = count - 1 + np.cumsum(new)
        stamps.append(chunk[time_column][new])
        count, last = int(index[-1]) + 1, tt[-1]
        rows.append(index)
        cols.append(chunk[source.tag_column].astype(str).map(code).to_numpy(dtype=int))
        vals.append(pd.to_numeric(chunk[source.value_column], errors="coerce").to_numpy(float))
    grid = np.full((count, len(tags)), np.nan)
    if count:
        r, c = np.concatenate(rows), np.concatenate(cols)
        twice = np.flatnonzero(np.bincount(r * len(tags) + c) > 1)
        if twice.size:
            row, tag = divmod(int(twice[0]), len(tags))
            raise DataError(
                f"{source.where}: tag {tags[tag]!r} has two values at time "
                f"{_time_column(stamps).iloc[row]}: one value per tag and time"
            )
        grid[r, c] = np.concatenate(vals)
    table = {time_column: _time_column(stamps)}
    table.update({tag: grid[:, n] for n, tag in enumerate(tags)})
    return pd.DataFrame(table, copy=False)


def _long_header(source: SqlSource, time_column: str) -> list[str]:
    """The tags of a long table (its distinct tag values), with the time column."""
    have = _header(source)
    missing = [c for c in (time_column, source.tag_column, source.value_column) if c not in have]
    if missing:
        raise DataError(
            f"{source.where}: no column {', '.join(map(repr, missing))} for the long layout "
            f"(time, tag, value); its columns are {', '.join(have[:12]) or 'none'} (name them "
            "with --time-column, --tag-column, --value-column)"
        )
    conn, result = _run(source, f"SELECT DISTINCT {_quoter(source)(source.tag_column)} FROM "
                                f"{source.selectable()}")  # fmt: skip
    with conn:
        try:
            return [time_column, *(str(r[0]) for r in result)]
        finally:
            result.close()


def _bindable(value: object) -> object:
    """A value as a database driver binds it: numpy and pandas scalars as Python's."""
    if isinstance(value, pd.Timestamp):
        return value.to_pydatetime()
    return value.item() if isinstance(value, np.generic) else value


def read_sql(
    source: SqlSource,
    model: ProcessModel,
    columns: dict[str, str] | None = None,
    time_column: str = "time",
    time_unit: str | None = None,
    default_columns: dict[str, str] | None = None,
    missing: tuple[str, ...] = (),
) -> Record:
    """Read a record from a database (`SqlSource`), as `read_record` reads a file.

    Parameters
    ----------
    source : SqlSource
        The database and the table or query.
    model : ProcessModel
        The model to judge the data against (a database stores none).
    columns, time_column, time_unit, default_columns, missing
        As `read_record`'s: the tag map, the time column and the unit of a numeric one,
        a model file's map, a historian's texts for no value.

    Returns
    -------
    Record
        The data in the model's units, split into gap-free segments; ``meta["source"]``
        names the database (without its password).

    Examples
    --------
    >>> import sqlite3, tempfile
    >>> import mpmkit
    >>> rec = mpmkit.simulate(mpmkit.models.wood_berry(), "none", "step", hours=2)
    >>> db = tempfile.mkdtemp() + "/plant.db"
    >>> with sqlite3.connect(db) as con:
    ...     _ = rec.to_pandas().to_sql("wb", con, index=False)
    >>> back = read_sql(SqlSource("sqlite:///" + db, table="wb"), rec.model)
    >>> back.n_samples, bool(np.allclose(back.y, rec.y))
    (120, True)
    """
    options = dict(columns=columns, time_column=time_column, time_unit=time_unit)
    options.update(default_columns=default_columns, missing=missing)
    return read_sql_since(source, model, None, **options)[0]


def read_sql_since(
    source: SqlSource, model: ProcessModel, since: object = None, **options
) -> tuple[Record, object, int]:
    """`read_sql` of the rows at time ``since`` or later (the database's own time value;
    None: every row): what ``monitor --follow`` reads anew.

    Returns
    -------
    tuple of (Record, object, int)
        The record, the database's time value of its last row, and the rows read.

    Examples
    --------
    >>> src = SqlSource("sqlite://", query="SELECT 1 AS time")
    >>> read_sql_since(src, None)
    Traceback (most recent call last):
    mpmkit.errors.SettingsError: a database stores no model: give --model
    """
    if model is None:
        raise SettingsError("a database stores no model: give --model", parameter="model")
    time_column = options.get("time_column", "time")
    if source.layout == "long":
        header = _long_header(source, time_column)
    else:
        header = _header(source)
    mapped = _merged_columns(header, options.get("columns") or {},
                             options.get("default_columns") or {})  # fmt: skip
    wanted = _wanted(source.where, header, model, mapped, time_column)
    cols = [time_column, *dict.fromkeys(c for c in wanted if c in header and c != time_column)]
    if source.layout == "long":
        df = _long(source, cols[1:], time_column, since)
    else:
        df = _wide(source, cols, time_column, since)
    if len(df) == 0:
        raise NoDataYet(f"{source.where}: no rows" + ("" if since is None else " since then"))
    last, rows = _bindable(df[time_column].iloc[-1]), len(df)
    missing = tuple(options.get("missing") or ())
    settings = HistorianSettings(mapped, time_column, options.get("time_unit"), 0.01, missing)
    labels = TableSource(source.where, RowLabels(), header=header)
    record = to_record(df, model, {"source": source.where}, settings, labels, consume=True)
    del df
    pa.default_memory_pool().release_unused()  # Arrow's buffers back (as a Parquet read)
    return record, last, rows
