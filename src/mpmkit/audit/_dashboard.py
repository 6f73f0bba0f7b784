"""The audit's dashboard: one page ranking a site's controllers by what their model
mismatch costs their MPC, then every sub-model of the site by its own cost, each linked
to its controller's diagnosis report (``reports/NAME.html``)."""

from __future__ import annotations

import html
import math
from datetime import UTC, datetime

from mpmkit._summary import Summary
from mpmkit.relevance import DEFAULT_PERFORMANCE_LOSS
from mpmkit.report import PAGE_CSS

__all__ = ["audit_summary", "dashboard_html", "submodels"]

_MORE_CSS = """
td.matters { background: #fde2e1; } td.harmless { background: #e3f4e1; }
td.inconclusive { background: #fff4d6; } td.failed { background: #eee; color: #900; }
"""


def _pct(v) -> str:
    if v is None:
        return "—"
    return "unstable" if isinstance(v, float) and math.isinf(v) else f"{100 * v:+.1f} %"


def _interval(iv) -> str:
    if not iv or iv[0] is None:
        return "—"
    hi = "+∞" if iv[1] is None else f"{100 * iv[1]:+.1f} %"
    return f"[{100 * iv[0]:+.1f} %, {hi}]"


def _first(row: dict) -> str:
    """The sub-model to re-identify first and what correcting it recovers, or —."""
    first = row.get("first")
    return "—" if not first else f"{first['channel']} ({_pct(first.get('recovery'))})"


def submodels(rows: list[dict]) -> list[dict]:
    """Every sub-model of every controller with a cost, most costly first.

    Returns
    -------
    list of dict
        ``controller``, ``channel``, ``relevance``, ``cost_increase``, ``interval``,
        ``recovery``, ``mismatch``.

    Examples
    --------
    >>> rows = [{"controller": "a", "channels": [{"channel": "Y/U", "cost_increase": 0.2}]},
    ...         {"controller": "b", "channels": [{"channel": "Y/V", "cost_increase": 0.5}]}]
    >>> [(s["controller"], s["channel"]) for s in submodels(rows)]
    [('b', 'Y/V'), ('a', 'Y/U')]
    """
    out = [
        {"controller": r["controller"], **ch}
        for r in rows
        if not r.get("error")
        for ch in r.get("channels", [])
        if ch.get("cost_increase") is not None
    ]
    return sorted(out, key=lambda s: (-s["cost_increase"], s["controller"], s["channel"]))


def audit_summary(result) -> Summary:
    """The controllers, most costly first: cost rise with its interval, the word, what to
    re-identify first, the decided share, or the error.

    Returns
    -------
    Summary
        One row per controller.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> row = {"controller": "a", "model": "m", "error": "no data"}
    >>> audit_summary(NS(site=NS(name="s"), rows=[row], ran=1, reused=0)).notes[-1]
    'a failed: no data'
    """
    rows, failed = [], []
    for r in result.rows:
        if r.get("error"):
            rows.append((r["controller"], r.get("model", ""), "failed", "—", "—", "—", "—"))
            failed.append(f"{r['controller']} failed: {r['error']}")
            continue
        fix = _first(r)
        d = r.get("decided", {})
        n = sum(d.values()) or 1
        rows.append((r["controller"], r["model"], r.get("verdict") or "—",
                     _pct(r.get("cost_increase")), _interval(r.get("interval")), fix,
                     f"{d.get('yes', 0) + d.get('no', 0)}/{n}"))  # fmt: skip
    head = ("controller", "model", "relevance", "cost rise", "95 % interval",
            "re-identify first (recovers)", "decided")  # fmt: skip
    title = (f"Audit of {result.site.name}: {len(result.rows)} controllers "
             f"({result.ran} diagnosed now, {result.reused} read back)")  # fmt: skip
    notes = ("cost rise: of the MPC's own objective on its operating profile when its model "
             "is replaced by the plant the data fitted; decided: channels yes or no of all",
             *failed)  # fmt: skip
    return Summary(title, head, tuple(rows), notes)


def _controller_rows(rows: list[dict]) -> str:
    out = []
    for r in rows:
        name = html.escape(r["controller"])
        link = f"<a href='reports/{name}.html'>{name}</a>"
        if r.get("error"):
            out.append(f"<tr><td>{name}</td><td>{html.escape(r.get('model', ''))}</td>"
                       f"<td class='failed' colspan=5>failed: {html.escape(r['error'])}</td>"
                       "</tr>")  # fmt: skip
            continue
        word = r.get("verdict") or "—"
        fix = _first(r)
        d = r.get("decided", {})
        cells = [
            link, html.escape(r["model"]), f"<td class='{word}'>{html.escape(word)}</td>",
            html.escape(f"{_pct(r.get('cost_increase'))} {_interval(r.get('interval'))}"),
            html.escape(fix), f"{d.get('yes', 0)} / {d.get('no', 0)} / {d.get('inconclusive', 0)}",
            f"{r.get('hours', 0):.1f} h",
        ]  # fmt: skip
        out.append("<tr>" + "".join(c if c.startswith("<td") else f"<td>{c}</td>" for c in cells)
                   + "</tr>")  # fmt: skip
    return "".join(out)


def _submodel_rows(rows: list[dict], most: int = 100) -> str:
    out = []
    for s in submodels(rows)[:most]:
        name = html.escape(s["controller"])
        word = s.get("relevance") or "—"
        out.append(
            f"<tr><td><a href='reports/{name}.html'>{name}</a></td>"
            f"<td>{html.escape(s['channel'])}</td><td class='{word}'>{html.escape(word)}</td>"
            f"<td>{html.escape(_pct(s['cost_increase']))}</td>"
            f"<td>{html.escape(_interval(s.get('interval')))}</td>"
            f"<td>{html.escape(_pct(s.get('recovery')))}</td>"
            f"<td>{html.escape(str(s.get('mismatch') or '—'))}</td></tr>"
        )
    return "".join(out)


def dashboard_html(result) -> str:
    """The dashboard page of an `AuditResult` (self-contained but for its links to the
    controllers' reports beside it).

    Returns
    -------
    str
        The page.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> from mpmkit.audit import Site
    >>> row = {"controller": "a", "model": "m", "error": "no data"}
    >>> page = dashboard_html(NS(site=Site("s", ()), rows=[row], ran=1, reused=0, seconds=1.0))
    >>> page.startswith("<!DOCTYPE html>"), "failed: no data" in page
    (True, True)
    """
    site = result.site
    made = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    failed = sum(1 for r in result.rows if r.get("error"))
    q = site.question()
    span = "whole record" if q["last_hours"] is None else f"last {q['last_hours']:g} h"
    loss = DEFAULT_PERFORMANCE_LOSS if q["performance_loss"] is None else q["performance_loss"]
    asked = (f"each controller's {span}; {q['tolerance']} tolerances; a cost rise over "
             f"{100 * loss:g} % matters")  # fmt: skip
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>Audit of {html.escape(site.name)}</title><style>{PAGE_CSS}{_MORE_CSS}</style>",
        "</head><body>",
        f"<h1>Model audit of {html.escape(site.name)}</h1>",
        f"<p class='note'>{len(result.rows)} controllers ({result.ran} diagnosed now, "
        f"{result.reused} read back, {failed} failed; this run {result.seconds:.1f} s); made "
        f"{made}. The question: {html.escape(asked)}.</p>",
        "<h2>Controllers, most costly mismatch first</h2>",
        "<table><thead><tr><th>controller</th><th>model</th><th>relevance</th>"
        "<th>cost rise of the MPC [95 %]</th><th>re-identify first (recovers)</th>"
        "<th>channels yes / no / inconclusive</th><th>data</th></tr></thead><tbody>",
        _controller_rows(result.rows),
        "</tbody></table>",
        "<p class='note'>Cost rise: of each MPC's own objective on its operating profile "
        "when its model is replaced by the plant its data fitted (each report says how). "
        "Click a controller for its diagnosis report.</p>",
        "<h2>Sub-models of the site, most costly first</h2>",
        "<table><thead><tr><th>controller</th><th>channel</th><th>relevance</th>"
        "<th>cost rise alone</th><th>95 % interval</th><th>correcting it recovers</th>"
        "<th>strict mismatch</th></tr></thead><tbody>",
        _submodel_rows(result.rows),
        "</tbody></table></body></html>",
    ]
    return "\n".join(parts)
