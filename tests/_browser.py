"""The headless browser the report tests open pages in (`make test` runs
``tools/ensure-browser`` first, which installs Debian's chromium where it can)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
]


def chromium() -> str:
    """The browser's path; a failure (not a skip) naming the package when there is none.
    Installs nothing itself."""
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if not found:
        pytest.fail(
            "no headless browser: run tools/ensure-browser (as root it installs Debian's "
            "chromium) or install Debian's package 'chromium'"
        )
    return found


def browser_command(profile: Path) -> list[str]:
    """The browser with the flags and a fresh profile folder, console messages on stderr."""
    return [chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--enable-logging=stderr"]


def dump_dom(page: Path, profile: Path) -> tuple[str, list[str]]:
    """The page's DOM after its scripts ran, and its console messages."""
    dom = subprocess.run(
        [
            *browser_command(profile),
            "--virtual-time-budget=5000",
            "--dump-dom",
            page.resolve().as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert dom.returncode == 0, dom.stderr[-2000:]
    return dom.stdout, [ln for ln in dom.stderr.splitlines() if ":CONSOLE" in ln]
