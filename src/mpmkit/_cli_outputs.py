"""The output files each ``mpmkit`` command writes, checked before any work
(`check_outputs`); where its data come from, a file or a database (`add_source`,
`data_of`), and the data-reading keywords its options give (`read_options`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mpmkit.files import check_output

__all__ = ["add_source", "check_outputs", "data_of", "read_options"]


def add_source(parser, live: bool = False) -> None:
    """``--source URL`` and the options that say where in the database the data are;
    ``live``: ``--node`` too, for an OPC UA server (``monitor``)."""
    title = "a database or an OPC UA server" if live else "a database"
    db = parser.add_argument_group(f"data source instead of DATA: {title}")
    live_help = "; or an OPC UA server: opc.tcp://host:4840/path with --node" if live else ""
    db.add_argument(
        "--source",
        default=None,
        metavar="URL",
        help="read a database through SQLAlchemy: sqlite:///plant.db, "
        f"postgresql+psycopg://user@host/db (give --model and --table or --query){live_help}",
    )
    db.add_argument("--table", default=None, help="--source: the table or view to read")
    db.add_argument("--query", default=None, help="--source: a SELECT whose rows are the data")
    db.add_argument(
        "--layout",
        choices=("wide", "long"),
        default="wide",
        help="--source: wide, a column per tag (default); long, a row per (time, tag, value)",
    )
    db.add_argument("--tag-column", default="tag", help="--layout long: tag column (default: tag)")
    db.add_argument(
        "--value-column", default="value", help="--layout long: value column (default: value)"
    )
    if live:
        db.add_argument(
            "--node",
            action="append",
            default=[],
            metavar="NAME=NODEID",
            help="--source opc.tcp://…: the OPC UA node of a model variable, e.g. "
            "CFF='ns=2;i=1001' (repeatable: every MV and CV)",
        )


def data_of(args: argparse.Namespace):
    """The data a command reads: a `mpmkit.data.SqlSource` for ``--source``, else the
    DATA path; exactly one of them.

    Returns
    -------
    SqlSource or str
        Where the data are.

    Examples
    --------
    >>> data_of(argparse.Namespace(data="d.csv", source=None, table=None, query=None))
    'd.csv'
    """
    from mpmkit.data import SqlSource
    from mpmkit.errors import SettingsError

    if (args.data is None) == (args.source is None):
        raise SettingsError("give DATA (a file) or --source URL (a database), one of them")
    if args.source is None:
        if args.table is not None or args.query is not None:
            raise SettingsError("--table and --query are for --source (a database)")
        return args.data
    return SqlSource(args.source, args.table, args.query, args.layout, args.tag_column,
                     args.value_column)  # fmt: skip


_PLOTS = (".png", ".pdf", ".svg")
_JSON, _HTML, _TOML = (".json",), (".html", ".htm"), (".toml",)
_DATA_IN, _MODEL_IN = ("data", "model"), ("model", "scenario", "excitation")
#: Per command: (attribute, flag, allowed suffixes) of each output file; the inputs an
#: output must not be.
_OUTPUTS = {
    "simulate": ([("out", "--out", (".csv", ".parquet", ".pq"))], _MODEL_IN),
    "diagnose": (
        [
            ("json", "--json", _JSON),
            ("plot", "--plot", _PLOTS),
            ("write_model", "--write-model", _TOML),
            ("html", "--html", _HTML),
        ],
        _DATA_IN,
    ),
    "monitor": (
        [
            ("json", "--json", (".jsonl", ".json")),
            ("plot", "--plot", _PLOTS),
            ("html", "--html", _HTML),
        ],
        _DATA_IN,
    ),
    "identify": (
        [("out", "--out", _TOML), ("report", "--report", _JSON), ("plot", "--plot", _PLOTS)],
        _DATA_IN,
    ),
    "design": (
        [
            ("out", "--out", _TOML),
            ("schedule", "--schedule", (".csv",)),
            ("json", "--json", _JSON),
            ("plot", "--plot", _PLOTS),
        ],
        _MODEL_IN,
    ),
    "campaign report": ([("html", "--html", _HTML)], ("file",)),
    "tolerances": ([("json", "--json", _JSON)], ("model",)),
    "model check": ([("json", "--json", _JSON)], ("name",)),
}


def _check(path, args: argparse.Namespace, flag: str, suffixes, inputs) -> None:
    check_output(
        path,
        force=getattr(args, "force", False),
        inputs=[p for p in inputs if p and Path(p).exists()],
        suffixes=suffixes,
        parameter=flag,
    )


def check_outputs(args: argparse.Namespace, command: str | None = None) -> None:
    """Check a command's output files before any work: each one's suffix, not an input,
    and not an existing file unless ``--force`` (``-`` is standard output).

    Returns
    -------
    None

    Examples
    --------
    >>> check_outputs(argparse.Namespace(out=None, model=None, scenario=None,
    ...                                  excitation="dither"), "simulate")
    """
    outputs, inputs = _OUTPUTS[command or args.command]
    given = [getattr(args, name, None) for name in inputs]
    for name, flag, suffixes in outputs:
        path = getattr(args, name, None)
        if path is None or path == "-":
            continue
        _check(path, args, flag, suffixes, given)
        if name == "plot" and (command or args.command) == "diagnose":
            base = Path(path)  # the phase and partial-correlation figures beside it
            for tag in ("-phase", "-pcc"):
                _check(str(base.with_name(base.stem + tag + base.suffix)), args, flag, None, given)


def read_options(args: argparse.Namespace, spec) -> dict:
    """The keywords of `mpmkit.data.read_record` the data options and the model file
    (``spec``, or None) give.

    Returns
    -------
    dict
        ``model``, ``columns``, ``default_columns``, ``time_column`` and, where the
        command has them, ``time_unit`` and ``missing``.

    Examples
    --------
    >>> read_options(argparse.Namespace(column=[], time_column="t"), None)["time_column"]
    't'
    """
    from mpmkit.cases import parse_columns

    out = {"model": None if spec is None else spec.model, "columns": parse_columns(args.column)}
    out.update(default_columns=spec.columns if spec else None, time_column=args.time_column)
    out.update({n: getattr(args, n) for n in ("time_unit", "missing") if hasattr(args, n)})
    return out
