"""The self-contained HTML report of one diagnosis of the user's own data
(``mpmkit diagnose DATA --html report.html``): the answer, the figures, the checks, the
settings; every figure embedded, nothing fetched."""

from __future__ import annotations

import base64
import html
import io
import json
import math
from datetime import UTC, datetime

from mpmkit.report._html import _CHECK_IMAGES, _CSS

__all__ = ["diagnosis_html"]


def _png(fig, caption: str) -> str:
    """``fig`` as an embedded PNG figure with its caption (the figure is closed)."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    data = base64.b64encode(buf.getvalue()).decode("ascii")
    alt = html.escape(caption)
    return (
        f"<figure><img src='data:image/png;base64,{data}' alt='{alt}'>"
        f"<figcaption>{alt}</figcaption></figure>"
    )


def _p(v) -> str:
    if v is None or not isinstance(v, (int, float)) or not math.isfinite(v):
        return "—"
    return f"{v:.3g}"


def _row_tests(pmr) -> str:
    """Each CV row's noise model and the tests that decide whether its fit may be read
    (whiteness, past MVs, element form, a break): a failed one withholds the row."""
    if pmr is None or not pmr.rows:
        return ""
    heads = [
        "CV",
        "samples",
        "noise σ",
        "noise model",
        "whiteness (Ljung–Box) p",
        "residual vs past MVs p",
        "element form p",
        "gain break p",
    ]
    unit = {v.name: v.unit for v in pmr.model.outputs}
    body = []
    for r in pmr.rows:
        sigma = r.get("noise_sigma")
        cells = [
            r["output"],
            str(r.get("n_samples", "—")),
            f"{sigma:.4g} {unit.get(r['output'], '')}" if sigma is not None else "—",
            str(r.get("noise_model") or "—"),
            _p(r.get("ljung_box_p")),
            _p(r.get("input_correlation_p")),
            _p(r.get("form_p")),
            _p(r.get("break_p")),
        ]
        body.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
    th = "".join(f"<th>{html.escape(h)}</th>" for h in heads)
    return (
        "<table><caption>Row tests of the time-domain fit (a p-value below the test's "
        "level withholds the row's verdicts: see the warnings)</caption>"
        f"<thead><tr>{th}</tr></thead><tbody>{''.join(body)}</tbody></table>"
    )


def _figures(diag) -> list[str]:
    """The cost of each mismatch (with control relevance), the ratios in band, the
    partial correlations and the record itself."""
    from mpmkit.diagnosis import true_ratio_of
    from mpmkit.report._control import plot_cost
    from mpmkit.report._trajectories import plot_trajectories

    out = []
    if diag.control is not None:
        out.append(
            _png(
                plot_cost(diag.control),
                "What each fitted mismatch costs the MPC on the operating profile "
                "(% rise of its cost), most costly first, with 95 % intervals",
            )
        )
    if diag.pmr is not None:
        truth = true_ratio_of(diag.pmr, diag.record)
        unit = diag.record.model.time_unit
        for kind, what in (
            ("magnitude", "|Π(ω)|, the plant-model ratio's magnitude"),
            ("phase", "ΔP(ω), the plant-model ratio's phase [rad]"),
        ):
            caption = f"{what} against frequency [rad/{unit}], with 95 % bands"
            out.append(_png(diag.pmr.plot(kind, truth=truth), caption))
    if diag.pcc is not None:
        out.append(_png(diag.pcc.plot(), "Partial correlations of each channel and the null"))
    out.append(
        _png(
            plot_trajectories(diag.record, "the record diagnosed"),
            "The record: CVs with their set-points and MVs, engineering units",
        )
    )
    return out


def _settings(diag, data: str, settings: dict | None) -> dict:
    rec = diag.record
    doc = {"data": data, "model": rec.model.name, "samples": rec.n_samples}
    doc["sample_time"] = f"{rec.model.sample_time:g} {rec.model.time_unit}"
    doc["segments"] = len(rec.segments)
    if diag.pmr is not None:
        p = diag.pmr
        doc.update(estimator=p.estimator, confidence=p.settings.tolerances.confidence)
        if p.nperseg:  # the spectral estimators' Welch segments (the time domain has none)
            doc.update(nperseg=p.nperseg, n_averages=p.n_averages)
    if rec.tuning is not None:
        doc["mpc_tuning"] = rec.tuning.to_dict()
        doc["mpc_tuning_source"] = rec.tuning_source
    doc.update(settings or {})
    if diag.control is not None:  # the threshold the relevance words used
        doc["performance_loss"] = diag.control.impact.threshold
    meta = {k: v for k, v in rec.meta.items() if k != "wall_seconds"}
    if meta:
        doc["record_metadata"] = meta
    return doc


def diagnosis_html(
    diag, data: str, settings: dict | None = None, command: str | None = None
) -> str:
    """One diagnosis as a self-contained HTML page.

    Parameters
    ----------
    diag : Diagnosis
        What `mpmkit.diagnosis.diagnose_record` returned.
    data : str
        The data's name, as the page shows it.
    settings : dict, optional
        The question and options the diagnosis was run with, shown as they are.
    command : str, optional
        The command line that made the page.

    Returns
    -------
    str
        The page: the answer (the control-relevant ranking first, then each method's
        verdict table with its intervals, Table 2's words), the figures embedded as PNG
        (each mismatch's cost, the PMR magnitude and phase in the loop's band, eq. 13–14),
        the row tests, every warning, the record's summary and the settings.

    Examples
    --------
    >>> import mpmkit
    >>> from mpmkit.diagnosis import diagnose_record
    >>> rec = mpmkit.simulate(mpmkit.models.wood_berry(), "none", "step", hours=5)
    >>> page = diagnosis_html(diagnose_record(rec, "pcc"), "wb.csv")
    >>> page.startswith("<!DOCTYPE html>"), page.count("data:image/png;base64,")
    (True, 2)
    """
    from importlib.metadata import version

    title = f"mpmkit diagnosis of {data}"
    warns = diag.all_warnings()
    warn_html = (
        "<ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in warns) + "</ul>"
        if warns
        else "<p>No warnings: the data passed every check.</p>"
    )
    made = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f"<p class='note'>Model {html.escape(diag.record.model.name)}; made {made} by "
        f"mpmkit {html.escape(version('mpmkit'))}"
        + (f" with <code>{html.escape(command)}</code>" if command else "")
        + ".</p>",
        "<h2>1. The answer</h2>",
        *(s.as_html() for s in diag.summaries()),
        "<h2>2. Figures</h2>",
        *_figures(diag),
        "<h2>3. Data checks and warnings</h2>",
        _row_tests(diag.pmr),
        warn_html,
        diag.record.summary().as_html(),
        "<h2>4. Settings</h2>",
        "<pre>"
        + html.escape(json.dumps(_settings(diag, data, settings), indent=2, default=str))
        + "</pre>",
        f"<script>{_CHECK_IMAGES}</script></body></html>",
    ]
    return "\n".join(p for p in parts if p)
