"""TOML files: "a built-in name or a file" in one place, lines for error messages, and the
one writer (`dump_toml`) every file mpmkit writes goes through."""

from __future__ import annotations

import errno
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import tomli_w

from mpmkit.errors import MpmkitError
from mpmkit.files import read_text_input, shown

__all__ = ["TomlSource", "dump_toml", "load_builtin_or_file", "toml_line"]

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


def dump_toml(data: Mapping[str, Any], comments: Iterable[str] = ()) -> str:
    """``data`` as TOML text, after a header of ``comments`` (one ``#`` line each).

    The header is followed by a blank line. The values are written by ``tomli-w``, so any
    string (quotes, backslashes, newlines, unicode) reads back as given; tuples are written
    as arrays. A top-level array of flat
    tables is written one ``[[name]]`` table after another, however short (``tomli-w``
    would write a short one inline). A comment holding a line break becomes several
    comment lines. TOML has no null: ``data`` holds no ``None``.

    Parameters
    ----------
    data
        The document: tables are mappings, arrays of tables lists of mappings.
    comments
        The header, before the data (each without its ``#``).

    Returns
    -------
    str
        The TOML text, ending in a newline.

    Examples
    --------
    >>> import tomllib
    >>> text = dump_toml({"name": 'a "q"', "element": [{"k": 1.5}]}, ["a model file"])
    >>> print(text, end="")
    # a model file
    <BLANKLINE>
    name = "a \\"q\\""
    <BLANKLINE>
    [[element]]
    k = 1.5
    >>> tomllib.loads(text)["name"]
    'a "q"'
    """
    head = "".join(
        f"# {line}".rstrip() + "\n" for c in comments for line in str(c).splitlines() or [""]
    )
    data = _plain(data)
    first = {k: v for k, v in data.items() if not (isinstance(v, dict) or _flat_tables(v))}
    chunks = [tomli_w.dumps(first)] if first else []
    for key, v in data.items():
        if isinstance(v, dict):
            chunks.append(tomli_w.dumps({key: v}))
        elif _flat_tables(v):
            name = tomli_w.dumps({key: 0}).removesuffix(" = 0\n")
            chunks += [f"[[{name}]]\n" + tomli_w.dumps(t) for t in v]
    return head + ("\n" if head else "") + "\n".join(chunks)


def _flat_tables(v: Any) -> bool:
    """A non-empty array of tables none of which holds a table (each can be written under
    its own ``[[name]]`` head)."""
    return (
        isinstance(v, list)
        and bool(v)
        and all(isinstance(t, dict) for t in v)
        and not any(
            isinstance(x, dict) or (isinstance(x, list) and any(isinstance(y, dict) for y in x))
            for t in v
            for x in t.values()
        )
    )


def _plain(v: Any) -> Any:
    """``v`` with every mapping a dict and every tuple a list (what ``tomli-w`` writes)."""
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_plain(x) for x in v]
    return v
