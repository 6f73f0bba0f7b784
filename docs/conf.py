"""Sphinx configuration of the mpmkit documentation (built offline: no intersphinx)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

project = "mpmkit"
author = "mpmkit developers"
copyright = "mpmkit developers"

extensions = [
    "sphinx.ext.autodoc",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
root_doc = "index"
default_role = "py:obj"  # `name` in a docstring links to it when documented

myst_heading_anchors = 3
autodoc_default_options = {"members": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()

html_theme = "alabaster"
html_title = "mpmkit"
html_theme_options = {"page_width": "1240px", "body_max_width": "none"}  # wide tables
html_static_path: list[str] = []

_LITERAL = re.compile(r"(``.+?``|`[^`]+`)")


def _escape_bars(app, what, name, obj, options, lines: list[str]) -> None:
    """Docstrings write |x| for an absolute value or a magnitude; to reST that is a
    substitution. Escape the bars outside literals and doctest blocks."""
    in_doctest = False
    for i, line in enumerate(lines):
        stripped = line.strip()
        if stripped.startswith(">>>"):
            in_doctest = True
        elif not stripped:
            in_doctest = False
        if in_doctest or "|" not in line:
            continue
        parts = _LITERAL.split(line)
        lines[i] = "".join(
            p if k % 2 else re.sub(r"(?<!\\)\|", r"\\|", p) for k, p in enumerate(parts)
        )


def setup(app) -> None:
    app.connect("autodoc-process-docstring", _escape_bars)
