"""Input files checked before they are read; output files written whole or not at all.

Every input file a user names (model, scenario, excitation, data, campaign files) goes
through `check_input` first: it must be a regular file (not a folder, a named pipe, a
device such as ``/dev/zero``, a socket or a loop of symbolic links) no larger than its
kind's bound, so a wrong path is one message naming it instead of a hang or an exhausted
memory.

Every output file a user names (data, JSON, plots, models, recipes, schedules, campaign
files and reports; `mpmkit reproduce` rewrites its own folder) goes through `write_atomic`:
the content is written to a
temporary file with a unique name in the target's folder and then renamed onto the
target, so a reader never sees half a file and two writers never share a temporary file.
Without ``force`` an existing target is refused, and the rename itself refuses to
clobber a file another process created meanwhile (a hard link, which fails when the
name exists).
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from mpmkit.errors import SettingsError

__all__ = [
    "DATA_BYTES",
    "TEXT_BYTES",
    "check_input",
    "check_output",
    "read_text_input",
    "shown",
    "write_atomic",
    "write_text_atomic",
]

#: Largest settings file (model, scenario, excitation recipe, physical scenario): real ones
#: are a few kB; 16 MiB is far beyond any and well inside memory.
TEXT_BYTES = 16 * 2**20
#: Largest data file (CSV or Parquet; an excitation schedule). Only the model's columns are
#: read from it, so a wide historian export may be far larger than what is held: 64 GiB
#: keeps an endless device or a wrong path from being read, not a real export.
DATA_BYTES = 64 * 2**30

_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def shown(text: object, limit: int = 120, quote: bool = False) -> str:
    """``text`` (a path, a name) for a message: cut to ``limit`` characters with its length
    said, so a pasted megabyte is not echoed back whole; ``quote``: in Python's quotes.

    Returns
    -------
    str
        ``str(text)``, or its first ``limit`` characters and ``… (N characters)``.

    Examples
    --------
    >>> shown("m" * 10, limit=4), shown("m" * 10, limit=4, quote=True)
    ('mmmm… (10 characters)', "'mmmm'… (10 characters)")
    """
    s = str(text)
    head = s[:limit]
    head = repr(head) if quote else head
    return head if len(s) <= limit else f"{head}… ({len(s)} characters)"


def _size(n: int) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("kiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n} bytes"


def check_input(
    path: str | Path,
    what: str,
    error: type[Exception] = SettingsError,
    max_bytes: int = TEXT_BYTES,
) -> Path:
    """``path`` checked as an input file before anything reads it.

    Parameters
    ----------
    path : str or Path
        The file a user named.
    what : str
        What it should hold, for the message (``"model"``, ``"data"``).
    error : exception type
        Raised (a `MpmkitError` subclass such as `DataError` or `ModelError`).
    max_bytes : int
        Largest size accepted (`TEXT_BYTES` for settings files, `DATA_BYTES` for data).

    Returns
    -------
    Path
        ``path``: an existing regular file of at most ``max_bytes``.

    Raises
    ------
    error
        One message naming the path and what it is instead: missing, a broken link or a
        loop of links, a folder, a pipe, a device, a socket, unreadable or too large.

    Examples
    --------
    >>> check_input("/dev/null", "model")
    Traceback (most recent call last):
    ...
    mpmkit.errors.SettingsError: /dev/null: is a character device, not a model file
    """
    p = Path(path)
    name = shown(p)
    st = _stat(p, name, what, error)
    for test, kind in _KINDS:
        if test(st.st_mode):
            raise error(f"{name}: is {kind}, not a {what} file")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{name}: is not a regular file, not a {what} file")
    if st.st_size > max_bytes:
        raise error(
            f"{name}: {_size(st.st_size)} is larger than a {what} file may be ({_size(max_bytes)})"
        )
    return p


def _stat(p: Path, name: str, what: str, error: type[Exception]) -> os.stat_result:
    """``p``'s status, following links; ``error`` saying why there is none."""
    try:
        return p.stat()  # follows links: a loop says ELOOP
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            raise error(f"{name}: the file name is too long") from None
        if exc.errno == errno.ELOOP:
            raise error(f"{name}: a loop of symbolic links, not a {what} file") from None
        if exc.errno == errno.ENOENT:
            broken = p.is_symlink()
            raise error(
                f"{name}: {'a symbolic link to a missing file' if broken else 'no such file'}"
            ) from None
        raise error(f"{name}: cannot be read: {exc.strerror}") from None


def _read_bounded(fh, limit: int, block: int = 1 << 20) -> bytes:
    """At most ``limit`` bytes of ``fh``, read a block at a time (one read of ``limit``
    would ask for that much memory up front)."""
    parts, n = [], 0
    while n < limit:
        part = fh.read(min(block, limit - n))
        if not part:
            break
        parts.append(part)
        n += len(part)
    return b"".join(parts)


def read_text_input(
    path: str | Path,
    what: str,
    error: type[Exception] = SettingsError,
    max_bytes: int = TEXT_BYTES,
) -> str:
    """The UTF-8 text of the input file ``path`` (`check_input` first; a byte-order mark
    allowed), read no further than ``max_bytes`` even if the file grows meanwhile.

    Returns
    -------
    str
        The file's text.

    Raises
    ------
    error
        As `check_input`, and for a file that is not UTF-8 (naming the line and byte).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> path = Path(tempfile.mkdtemp()) / "model.toml"
    >>> _ = path.write_text('name = "heater"\\n', encoding="utf-8")
    >>> read_text_input(path, "model")
    'name = "heater"\\n'
    """
    p = check_input(path, what, error, max_bytes)
    try:
        with open(p, "rb") as fh:
            data = _read_bounded(fh, max_bytes + 1)
    except OSError as exc:
        raise error(f"{shown(p)}: cannot be read: {exc.strerror}") from None
    if len(data) > max_bytes:
        raise error(f"{shown(p)}: grew past {_size(max_bytes)} while being read")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise error(
            f"{shown(p)}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start}); save the {what} file as UTF-8"
        ) from None


def _read_umask() -> int:
    mask = os.umask(0o022)  # the only way to read it is to set it: once, at import
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def check_output(
    path: str | Path,
    *,
    force: bool = True,
    inputs: Iterable[str | Path | None] = (),
    suffixes: tuple[str, ...] | None = None,
    parameter: str | None = None,
) -> Path:
    """``path`` checked as an output before any work is done.

    Returns
    -------
    Path
        ``path`` as a `Path`: not a folder, not one of ``inputs``, with one of ``suffixes``,
        and not an existing file unless ``force``.

    Raises
    ------
    SettingsError
        Naming ``parameter``, when ``path`` names a folder, one of ``inputs``, has a suffix
        outside ``suffixes``, or exists and ``force`` is false.

    Examples
    --------
    >>> check_output("diag.json", suffixes=(".json",))
    PosixPath('diag.json')
    >>> check_output("diag.txt", suffixes=(".json",), parameter="json")
    Traceback (most recent call last):
    ...
    mpmkit.errors.SettingsError: json='diag.txt': the file name must end in .json
    """
    out = Path(path)
    label = f"{parameter}={str(path)!r}" if parameter else str(path)
    if out.is_dir():
        raise SettingsError(f"{label} is a folder; name a file in it", parameter=parameter)
    for src in inputs:
        if src is not None and Path(src).exists() and _same(out, Path(src)):
            raise SettingsError(
                f"{label} would overwrite the input file {src}", parameter=parameter
            )
    if suffixes is not None and out.suffix.lower() not in suffixes:
        raise SettingsError(
            f"{label}: the file name must end in {' or '.join(suffixes)}", parameter=parameter
        )
    if out.exists() and not force:
        raise SettingsError(
            f"{label} exists; choose another name or overwrite it with --force",
            parameter=parameter,
        )
    return out


def _same(a: Path, b: Path) -> bool:
    try:
        return a.exists() and os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


def write_atomic(path: str | Path, write: Callable[[Path], None], force: bool = True) -> Path:
    """Call ``write(tmp)`` on a unique temporary file beside ``path``, then rename it onto
    ``path`` (refusing an existing ``path`` unless ``force``); the temporary file is
    removed whatever happens, so ``path`` is whole or absent.

    Returns
    -------
    Path
        ``path``, now written.

    Raises
    ------
    SettingsError
        When ``path`` exists and ``force`` is false.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> path = Path(tempfile.mkdtemp()) / "out.txt"
    >>> write_atomic(path, lambda tmp: tmp.write_text("done")).read_text()
    'done'
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual mode
        write(tmp)
        if force:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # fails if the name exists: no clobbering, even in a race
            except FileExistsError:
                raise SettingsError(
                    f"{path} exists (another process wrote it meanwhile?); "
                    "overwrite it with --force"
                ) from None
            except OSError:  # a file system without hard links
                if path.exists():
                    raise SettingsError(f"{path} exists; overwrite it with --force") from None
                os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_text_atomic(path: str | Path, text: str, force: bool = True) -> Path:
    """`write_atomic` of a UTF-8 text.

    Returns
    -------
    Path
        ``path``, now holding ``text``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> path = write_text_atomic(Path(tempfile.mkdtemp()) / "note.txt", "matched\\n")
    >>> path.read_text()
    'matched\\n'
    """
    return write_atomic(path, lambda p: p.write_text(text, encoding="utf-8"), force)
