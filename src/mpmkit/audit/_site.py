"""A site file (``mpmkit audit site.toml``): the controllers of a site, each a model file
and a data source, and the question every one of them is asked.

.. code-block:: toml

    [audit]
    name = "Concentrator"       # shown on the dashboard
    last = "24h"                # each record's last 24 h (default: the whole record)
    tolerance = "control"       # or "strict"
    performance_loss = 0.1      # the cost rise that matters

    [[controller]]
    name = "mill-1"
    model = "mill1.toml"        # a model file (relative to this file) or a built-in name
    data = "mill1.parquet"      # a CSV or Parquet file, or:

    [[controller]]
    name = "flotation"
    model = "flot.toml"
    source = "sqlite:///plant.db"   # a database (relative sqlite paths: to this file)
    table = "flot_10s"              # or query = "SELECT …"
    layout = "long"                 # wide (default) or long
    time_column = "ts"
    columns = { "FIC-101.PV" = "FEED" }
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path

from mpmkit.errors import SettingsError
from mpmkit.files import check_input
from mpmkit.models import parse_duration

__all__ = ["Controller", "Site", "load_site"]

_AUDIT_KEYS = {"name", "last", "tolerance", "performance_loss"}
_KEYS = {"name", "model", "data", "source", "table", "query", "layout", "tag_column",
         "value_column", "time_column", "time_unit", "columns", "missing"}  # fmt: skip
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,79}$")


@dataclass(frozen=True)
class Controller:
    """One MPC application of the site: its model and where its data are (paths already
    resolved against the site file's folder).

    Examples
    --------
    >>> Controller("mill-1", "mill", data="mill1.parquet").key()[:8]  # doctest: +SKIP
    '3f0c9b1e'
    """

    name: str
    model: str
    data: str | None = None
    source: str | None = None
    table: str | None = None
    query: str | None = None
    layout: str = "wide"
    tag_column: str = "tag"
    value_column: str = "value"
    time_column: str = "time"
    time_unit: str | None = None
    columns: dict[str, str] = field(default_factory=dict)
    missing: tuple[str, ...] = ()

    def key(self, question: dict | None = None) -> str:
        """A digest of the entry, the question and the data's identity (a file's size and
        modification time): a rerun redoes a controller only when one of them changed."""
        doc = {**asdict(self), "question": question or {}}
        if self.data is not None and Path(self.data).exists():
            st = Path(self.data).stat()
            doc["data_identity"] = [st.st_size, st.st_mtime_ns]
        text = json.dumps(doc, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Site:
    """A site file's controllers and question."""

    name: str
    controllers: tuple[Controller, ...]
    last: float | None = None  # hours
    tolerance: str = "control"
    performance_loss: float | None = None
    source: str = ""

    def question(self) -> dict:
        return {"last_hours": self.last, "tolerance": self.tolerance,
                "performance_loss": self.performance_loss}  # fmt: skip


def _where(path: Path, block: str, k: int | None = None) -> str:
    return f"{path}: [{block}]" if k is None else f"{path}: [[{block}]] #{k + 1}"


def _controller(path: Path, k: int, entry: object) -> Controller:
    where = _where(path, "controller", k)
    if not isinstance(entry, dict):
        raise SettingsError(f"{where}: a table of settings, not {entry!r}")
    unknown = sorted(set(entry) - _KEYS)
    if unknown:
        raise SettingsError(f"{where}: unknown key(s) {', '.join(unknown)}; known: "
                            f"{', '.join(sorted(_KEYS))}")  # fmt: skip
    name = entry.get("name")
    if not isinstance(name, str) or not _NAME.match(name):
        raise SettingsError(
            f"{where}: name {name!r}: give each controller a name of letters, digits, '.', "
            "'_' and '-' (it names its report file)"
        )
    where = f"{path}: controller {name!r}"
    if not isinstance(entry.get("model"), str):
        raise SettingsError(f"{where}: no model (a model file or a built-in name)")
    if ("data" in entry) == ("source" in entry):
        raise SettingsError(f"{where}: give data (a file) or source (a database), one of them")
    here = path.resolve().parent
    values = dict(entry)
    model = values["model"]
    if not re.fullmatch(r"[a-z0-9\-]+", model) or (here / model).exists():
        values["model"] = str(here / model)  # a file beside the site file
    if "data" in values:
        values["data"] = str(here / values["data"])
    src = values.get("source")
    if isinstance(src, str) and src.startswith("sqlite:///") and not src.startswith("sqlite:////"):
        values["source"] = "sqlite:///" + str(here / src.removeprefix("sqlite:///"))
    columns = values.get("columns", {})
    if not isinstance(columns, dict) or not all(isinstance(v, str) for v in columns.values()):
        raise SettingsError(f"{where}: columns: a table of tag = variable names")
    values["missing"] = tuple(values.get("missing", ()))
    return Controller(**values)


def load_site(path: str | Path) -> Site:
    """Read a site file (the module's format); errors name the file, the entry and key.

    Returns
    -------
    Site
        The controllers (paths resolved against the file's folder) and the question.

    Examples
    --------
    >>> import tempfile
    >>> f = Path(tempfile.mkdtemp()) / "site.toml"
    >>> _ = f.write_text('[[controller]]\\nname = "a"\\nmodel = "mill"\\ndata = "a.csv"\\n')
    >>> site = load_site(f)
    >>> site.controllers[0].name, Path(site.controllers[0].data).name, site.last
    ('a', 'a.csv', None)
    """
    path = Path(path)
    check_input(path, "site file")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SettingsError(f"{path}: not a TOML file: {exc}") from None
    head = doc.get("audit", {})
    unknown = sorted(set(head) - _AUDIT_KEYS) + sorted(set(doc) - {"audit", "controller"})
    if unknown:
        raise SettingsError(f"{path}: unknown key(s) {', '.join(unknown)}")
    entries = doc.get("controller", [])
    if not isinstance(entries, list) or not entries:
        raise SettingsError(f"{path}: no [[controller]] entries: nothing to audit")
    controllers = tuple(_controller(path, k, e) for k, e in enumerate(entries))
    names = [c.name for c in controllers]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise SettingsError(f"{path}: controller name(s) given twice: {', '.join(twice)}")
    last = head.get("last")
    hours = None if last is None else parse_duration(last, "h", "last")
    tolerance = head.get("tolerance", "control")
    if tolerance not in ("control", "strict"):
        raise SettingsError(f"{_where(path, 'audit')}: tolerance {tolerance!r}: control or strict")
    loss = head.get("performance_loss")
    if loss is not None and not (isinstance(loss, (int, float)) and 0 < loss < 100):
        raise SettingsError(f"{_where(path, 'audit')}: performance_loss {loss!r}: a share > 0")
    name = str(head.get("name", path.stem))
    return Site(name, controllers, hours, tolerance, loss, str(path))
