"""What ``mpmkit identify`` writes beside the model file: the report and the figure."""

from __future__ import annotations

import json
from pathlib import Path

from mpmkit.files import write_atomic, write_text_atomic
from mpmkit.identification._plots import plot_identification

__all__ = ["write_reports"]


def write_reports(
    idn, report: str | None, plot: str | None, command: str = "", force: bool = False
) -> list[str]:
    """Write an identification's JSON report (with the ``command`` that made it) and its
    figure of step responses, each when asked for.

    Returns
    -------
    list of str
        ``wrote PATH`` per file written.

    Examples
    --------
    >>> write_reports(None, None, None)
    []
    """
    lines = []
    if report:
        doc = {"command": command, **idn.to_dict()}
        path = write_text_atomic(report, json.dumps(doc, indent=2) + "\n", force)
        lines.append(f"wrote {path}")
    if plot:
        fig = plot_identification(idn)
        fmt = Path(plot).suffix.lstrip(".").lower()
        path = write_atomic(plot, lambda tmp: fig.savefig(tmp, dpi=100, format=fmt), force)
        lines.append(f"wrote {path}")
    return lines
