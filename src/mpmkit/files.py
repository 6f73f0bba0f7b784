"""Writing output files safely: checked before any work, written whole or not at all.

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

import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from mpmkit.errors import SettingsError

__all__ = ["check_output", "write_atomic", "write_text_atomic"]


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

    Raises `SettingsError` (naming ``parameter``) when it names a folder, one of
    ``inputs``, has a suffix outside ``suffixes``, or exists and ``force`` is false.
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
    removed whatever happens."""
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
    """`write_atomic` of a UTF-8 text."""
    return write_atomic(path, lambda p: p.write_text(text, encoding="utf-8"), force)
