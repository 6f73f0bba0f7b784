"""TOML input files: "a built-in name or a file" in one place, and lines for error messages."""

from __future__ import annotations

import errno
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from mpmkit.errors import MpmkitError
from mpmkit.files import read_text_input, shown

__all__ = ["TomlSource", "load_builtin_or_file", "toml_line"]

T = TypeVar("T")


@dataclass(frozen=True)
class TomlSource:
    """A parsed TOML file: its path, its text (for line numbers) and its content.

    Examples
    --------
    >>> from mpmkit.errors import ModelError
    >>> import tempfile
    >>> from pathlib import Path
    >>> path = Path(tempfile.mkdtemp()) / "heater.toml"
    >>> _ = path.write_text('name = "heater"\\n', encoding="utf-8")
    >>> load_builtin_or_file(path, {}, "model", ModelError).doc
    {'name': 'heater'}
    """

    path: Path
    text: str
    doc: dict

    def line(self, table: str | None, index: int, key: str) -> int | None:
        """`toml_line` in this file."""
        return toml_line(self.text, table, index, key)

    def check_top(self, allowed, error: type[MpmkitError], what: str = "key") -> None:
        """Raise ``error`` naming the file and line of a top-level key not ``allowed``."""
        for key in self.doc:
            if key not in allowed:
                raise error(
                    f"{self.path}:{self.line(None, 0, key) or '?'}: unknown {what} {key!r} "
                    f"(allowed: {', '.join(allowed)})"
                )

    def tables(self, name: str, error: type[MpmkitError]) -> list[dict]:
        """The ``[[name]]`` tables (none: empty); ``error`` if ``name`` is not an array."""
        tables = self.doc.get(name, [])
        if not isinstance(tables, list):
            raise error(f"{self.path}: {name!r} must be an array of tables ([[{name}]])")
        return tables


def load_builtin_or_file(
    spec: str | Path, builtins: Mapping[str, T], what: str, error: type[MpmkitError]
) -> T | TomlSource:
    """``builtins[spec]`` when ``spec`` names a built-in, else the parsed TOML file ``spec``.

    Raises ``error`` (a `MpmkitError` subclass) when it is neither, or not valid TOML.

    Returns
    -------
    object or TomlSource
        The built-in (``builtins[spec]``), or the file's path, text and parsed content.

    Examples
    --------
    >>> from mpmkit.errors import ModelError
    >>> load_builtin_or_file("mill", {"mill": "the built-in"}, "model", ModelError)
    'the built-in'
    """
    if isinstance(spec, str) and spec in builtins:
        return builtins[spec]
    path = Path(spec)
    if _missing(path):
        raise error(
            f"{what} {shown(spec, quote=True)} is neither a built-in ({', '.join(builtins)}) "
            "nor an existing file"
        )
    text = read_text_input(path, what, error)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:  # tables or arrays nested thousands deep
        raise error(f"{path}: not valid TOML: nested too deeply") from None
    return TomlSource(path, text, doc)


def _missing(path: Path) -> bool:
    """Nothing at ``path``, not even a broken link (a name the system refuses is missing:
    it cannot be a file)."""
    try:
        path.lstat()
    except FileNotFoundError:
        return True
    except OSError as exc:
        return exc.errno == errno.ENAMETOOLONG
    return False


def toml_line(text: str, table: str | None, index: int, key: str) -> int | None:
    """1-based line of ``key`` inside the ``index``-th ``[[table]]`` (top level if None).

    Returns
    -------
    int or None
        The line number, or None when the key is not found.

    Examples
    --------
    >>> text = 'name = "x"\\n[[element]]\\noutput = "A"\\n[[element]]\\noutput = "B"\\n'
    >>> toml_line(text, "element", 1, "output")
    5
    """
    lines = text.splitlines()
    if table is None:
        start, stop = 0, len(lines)
        for n, ln in enumerate(lines):
            if ln.strip().startswith("["):
                stop = n
                break
    else:
        heads = [
            n
            for n, ln in enumerate(lines)
            if ln.split("#")[0].strip().replace(" ", "") in (f"[[{table}]]", f"[{table}]")
        ]
        if index >= len(heads):
            return None
        start = heads[index]
        stop = next(
            (n for n in range(start + 1, len(lines)) if lines[n].strip().startswith("[")),
            len(lines),
        )
    for n in range(start, stop):
        if lines[n].split("=")[0].strip().strip('"') == key:
            return n + 1
    return start + 1 if table is not None else None
