"""Servers the tests start on this machine, on the loopback address only, and stop after.

`postgres` runs a throw-away PostgreSQL cluster in a temporary folder (`make test` runs
``tools/ensure-postgres`` first, which installs Debian's server where it can; this module
installs nothing). As root the server runs as the ``postgres`` user, as it must.
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import pytest


def _program(name: str) -> str:
    found = shutil.which(name) or next(
        iter(sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"), reverse=True)), None
    )
    if not found:
        pytest.fail(
            f"no PostgreSQL {name}: run tools/ensure-postgres (as root it installs Debian's "
            "postgresql) or install Debian's package 'postgresql'"
        )
    return found


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def postgres():
    """A PostgreSQL server on 127.0.0.1 with database ``postgres`` and user ``mpmkit``
    (trust authentication); yields its SQLAlchemy URL, stops and deletes it after."""
    initdb, pg_ctl = _program("initdb"), _program("pg_ctl")
    root = os.geteuid() == 0
    folder = Path(tempfile.mkdtemp(prefix="mpmkit-pg-"))
    data = folder / "data"
    as_user: list[str] = []
    if root:  # the server refuses to run as root
        user = pwd.getpwnam("postgres")
        os.chown(folder, user.pw_uid, user.pw_gid)
        as_user = ["runuser", "-u", "postgres", "--"]
    port = free_port()
    run = dict(check=True, capture_output=True, text=True, timeout=120)
    try:
        subprocess.run([*as_user, initdb, "-D", str(data), "-A", "trust", "-U", "mpmkit",
                        "-E", "UTF8", "--no-sync"], **run)  # fmt: skip
        options = f"-h 127.0.0.1 -p {port} -k {folder} -F -c fsync=off"
        subprocess.run([*as_user, pg_ctl, "-D", str(data), "-l", str(folder / "log"), "-w",
                        "-o", options, "start"], **run)  # fmt: skip
        yield f"postgresql+psycopg://mpmkit@127.0.0.1:{port}/postgres"
    finally:
        if data.exists():
            subprocess.run([*as_user, pg_ctl, "-D", str(data), "-m", "immediate", "-w",
                            "stop"], capture_output=True, timeout=60)  # fmt: skip
        shutil.rmtree(folder, ignore_errors=True)
