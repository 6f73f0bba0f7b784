"""Data from a database: SQLite (embedded) and a real PostgreSQL server this test run
starts on 127.0.0.1, in the wide and the long layout, read as a CSV export of the same
rows is read; ``monitor --follow`` on a table other processes append to."""

import json
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
import sqlalchemy as sa

from _servers import postgres
from mpmkit.cli import main
from mpmkit.data import SqlSource, read_record, read_sql
from mpmkit.errors import DataError, SettingsError
from mpmkit.models import wood_berry
from mpmkit.simulation import simulate

NOISE = {"XD": 0.01, "XB": 0.01}


def _export(rec) -> pd.DataFrame:
    """The record as a historian exports it: timestamps, a column per tag, no metadata."""
    df = rec.to_pandas()
    start = pd.Timestamp("2026-03-01 06:00:00")
    df["time"] = (start + pd.to_timedelta(np.round(df["time"] * 60), unit="s")).dt.strftime(
        "%Y-%m-%d %H:%M:%S"
    )
    return df


def _long(df: pd.DataFrame) -> pd.DataFrame:
    long = df.melt(id_vars="time", var_name="tag", value_name="value")
    return long.sample(frac=1.0, random_state=1)  # stored in no order: the reader sorts


@pytest.fixture(scope="module")
def table():
    rec = simulate(wood_berry(), "wood-berry-drift", "dither", duration=600.0, seed=5,
                   noise=NOISE)  # fmt: skip
    return _export(rec)


@pytest.fixture(scope="module")
def sqlite_db(table, tmp_path_factory):
    path = tmp_path_factory.mktemp("db") / "plant.db"
    with sqlite3.connect(path) as con:
        table.to_sql("wb", con, index=False)
        _long(table).to_sql("hist", con, index=False)
    return path


@pytest.fixture(scope="module")
def pg(table):
    with postgres() as url:
        engine = sa.create_engine(url)
        typed = table.assign(time=pd.to_datetime(table["time"]))  # a real TIMESTAMP column
        typed.to_sql("wb", engine, index=False)
        _long(typed).to_sql("hist", engine, index=False)
        engine.dispose()
        yield url


@pytest.fixture(scope="module")
def from_csv(table, tmp_path_factory):
    path = tmp_path_factory.mktemp("csv") / "export.csv"
    table.to_csv(path, index=False)
    return read_record(path, wood_berry())


def _same(a, b) -> None:
    assert a.segments == b.segments
    for x, y in ((a.time, b.time), (a.u, b.u), (a.y, b.y), (a.r, b.r)):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)  # the same numbers, read twice


@pytest.mark.parametrize("layout", ["wide", "long"])
def test_sqlite_reads_as_the_csv_export_of_the_same_rows(sqlite_db, from_csv, layout):
    src = SqlSource(f"sqlite:///{sqlite_db}", table="wb" if layout == "wide" else "hist",
                    layout=layout)  # fmt: skip
    _same(read_sql(src, wood_berry()), from_csv)


@pytest.mark.parametrize("layout", ["wide", "long"])
def test_postgresql_reads_as_the_csv_export_of_the_same_rows(pg, from_csv, layout):
    src = SqlSource(pg, table="wb" if layout == "wide" else "hist", layout=layout)
    _same(read_sql(src, wood_berry(), time_unit=None), from_csv)


def test_a_query_a_tag_map_and_a_small_chunk(sqlite_db, from_csv):
    query = "SELECT time, R AS \"FIC-1.PV\", S, XD, XB FROM wb WHERE time >= '2026-03-01 08:00:00'"
    src = SqlSource(f"sqlite:///{sqlite_db}", query=query, chunk_rows=37)
    rec = read_sql(src, wood_berry(), columns={"FIC-1.PV": "R"})
    assert rec.n_samples == 600 - 120 and rec.r is None  # from 2 h on, no set-points
    np.testing.assert_allclose(rec.u, from_csv.u[120:], rtol=0, atol=1e-12)


def test_a_missing_value_in_the_long_layout_is_a_gap(tmp_path, table):
    long = _long(table)
    gone = long[(long["tag"] == "XD") & (long["time"] == "2026-03-01 09:00:00")].index
    path = tmp_path / "gap.db"
    with sqlite3.connect(path) as con:
        long.drop(gone).to_sql("hist", con, index=False)
    with pytest.warns(UserWarning, match="missing or non-finite values"):
        rec = read_sql(SqlSource(f"sqlite:///{path}", table="hist", layout="long"), wood_berry())
    assert rec.segments == (0, 180)  # 09:00 is sample 180: the gap splits the record there
    assert rec.n_samples == 599


def test_what_a_database_cannot_give_is_said(sqlite_db, tmp_path):
    url, model = f"sqlite:///{sqlite_db}", wood_berry()
    with pytest.raises(DataError, match=r"table nope: no such table; the database has: hist, wb"):
        read_sql(SqlSource(url, table="nope"), model)
    with pytest.raises(DataError, match=r"no time column 'stamp'"):
        read_sql(SqlSource(url, table="wb"), model, time_column="stamp")
    with pytest.raises(DataError, match=r"no column 'tag', 'value' for the long layout"):
        read_sql(SqlSource(url, table="wb", layout="long"), model)
    with pytest.raises(DataError, match=r"query: .*no such column: nosuch"):
        read_sql(SqlSource(url, query="SELECT nosuch FROM wb"), model)
    with pytest.raises(SettingsError, match="not a database URL SQLAlchemy can open"):
        read_sql(SqlSource("nodb://x", table="wb"), model)
    with pytest.raises(SettingsError, match="give --model"):
        read_sql(SqlSource(url, table="wb"), None)
    twice = tmp_path / "twice.db"
    with sqlite3.connect(twice) as con:
        pd.DataFrame({"time": [0.0, 1.0, 1.0], "tag": ["XD"] * 3, "value": [1.0] * 3}).to_sql(
            "hist", con, index=False
        )
    with pytest.raises(DataError, match=r"tag 'XD' has two values at time 1\.0"):
        read_sql(SqlSource(f"sqlite:///{twice}", table="hist", layout="long"), model)


def test_diagnose_from_a_database_on_the_command_line(pg, sqlite_db, tmp_path, capsys):
    out = {}
    for name, url in (("sqlite", f"sqlite:///{sqlite_db}"), ("postgresql", pg)):
        doc = tmp_path / f"{name}.json"
        args = ["diagnose", "--source", url, "--table", "hist", "--layout", "long"]
        assert main([*args, "--model", "wood-berry", "--json", str(doc)]) == 0
        out[name] = json.loads(doc.read_text(encoding="utf-8"))
    capsys.readouterr()
    a, b = out["sqlite"]["channels"], out["postgresql"]["channels"]
    for x, y in zip(a, b, strict=True):  # one table in two databases: one answer
        assert x["mismatch"] == y["mismatch"]
        assert x["gain"]["ratio"] == pytest.approx(y["gain"]["ratio"], rel=1e-9)
    assert "***" in out["postgresql"]["data"] or "@127.0.0.1" in out["postgresql"]["data"]
    assert main(["diagnose", "--source", pg, "--table", "wb"]) == 2
    assert "give --model" in capsys.readouterr().err
    assert (
        main(["diagnose", "x.csv", "--source", pg, "--table", "wb", "--model", "wood-berry"]) == 2
    )
    assert "one of them" in capsys.readouterr().err


@pytest.mark.parametrize("db", ["sqlite", "postgresql"])
def test_monitor_follows_a_growing_table_as_it_reads_the_whole(db, pg, table, tmp_path):
    url = f"sqlite:///{tmp_path / 'live.db'}" if db == "sqlite" else pg
    if db == "postgresql":
        with sa.create_engine(url).begin() as c:
            c.execute(sa.text("DROP TABLE IF EXISTS live"))
    rows = table.assign(time=pd.to_datetime(table["time"])) if db == "postgresql" else table
    base = ["monitor", "--source", url, "--table", "live", "--model", "wood-berry"]
    base += ["--window", "200", "--every", "50", "--quiet"]
    engine = sa.create_engine(url)
    rows.iloc[:150].to_sql("live", engine, index=False)  # the first rows only
    cmd = [sys.executable, "-m", "mpmkit", *base, "--follow", "--poll", "0.1",
           "--json", str(tmp_path / "follow.jsonl")]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for a in range(150, len(rows), 45):  # rows arrive in pieces while it follows
            time.sleep(0.4)
            rows.iloc[a : a + 45].to_sql("live", engine, index=False, if_exists="append")
        engine.dispose()
        follow = tmp_path / "follow.jsonl"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # every window of the table written
            if follow.exists() and len(follow.read_text(encoding="utf-8").splitlines()) >= 8:
                break
            time.sleep(0.2)
        time.sleep(1.0)
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert main([*base, "--json", str(tmp_path / "batch.jsonl")]) == 0
    got, want = ([json.loads(x) for x in (tmp_path / f).read_text(encoding="utf-8").splitlines()]
                 for f in ("follow.jsonl", "batch.jsonl"))  # fmt: skip
    assert len(got) == len(want) == 8  # windows every 50 samples from 200 to 600 (+ warm-up)
    for g, w in zip(got, want, strict=True):
        assert g["end"] == pytest.approx(w["end"], abs=1e-9)
        for cg, cw in zip(g["channels"], w["channels"], strict=True):
            assert cg["gain"]["ratio"] == pytest.approx(cw["gain"]["ratio"], rel=1e-9)
