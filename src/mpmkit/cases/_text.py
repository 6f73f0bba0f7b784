"""What the case-study commands take and say: a campaign's inputs as typed and its
outcome; the case studies' closing lines (`mpmkit reproduce`)."""

from __future__ import annotations

from collections.abc import Mapping

from mpmkit.cases._resolve import campaign_model
from mpmkit.errors import SettingsError

__all__ = [
    "RETRY_NOTE",
    "campaign_outcome",
    "campaign_request",
    "case_study_lines",
    "diagnosis_files",
    "nonlinear_study_lines",
]

#: What to do about failed cases.
RETRY_NOTE = "their errors are in the file. Rerun with --retry-failed to run them again"

#: Options of ``mpmkit campaign`` passed on to `mpmkit.campaign.run_campaign` as they are.
_RUN = ("workers", "scheduler", "retry_failed", "force")  # run_campaign's own keywords
_DRAWN = ("null_share", "plant", "excitation")  # CampaignSettings fields as typed


def campaign_request(typed: Mapping) -> dict:
    """The keywords of `mpmkit.campaign.run_campaign` from a campaign's options as typed
    (``cases``, ``seed``, ``out``, ``hours`` as ``H[,H…]``, ``noise`` as ``CV=σ,…`` or
    ``none``, ``model``, ``spread``, ``quiet`` and those passed as they are).

    Returns
    -------
    dict
        Keywords for `run_campaign`: ``settings`` (a `CampaignSettings`), ``out`` and the
        run's own options.

    Examples
    --------
    >>> typed = dict(cases=4, seed=0, out="c.parquet", hours="24,60", noise="none",
    ...              model=None, spread=None, quiet=True, workers=1, scheduler=None,
    ...              null_share=0.2, retry_failed=False, force=False, plant=None,
    ...              excitation="dither")
    >>> campaign_request(typed)["settings"].hours
    [24.0, 60.0]
    """
    from mpmkit.simulation import parse_sigmas

    if typed["cases"] is None or typed["out"] is None:
        raise SettingsError("mpmkit campaign needs --cases N and --out FILE.parquet")
    try:
        hours = [float(h) for h in typed["hours"].split(",")]
    except ValueError:
        raise SettingsError(f"--hours {typed['hours']!r}: expected H[,H…]") from None
    noise = typed["noise"]
    noise = None if noise in ("", "none") else parse_sigmas(noise, "--noise")
    model = None if typed["model"] is None else campaign_model(typed["model"])
    if typed["spread"] is not None and model is None:
        raise SettingsError("--spread applies to a campaign over --model FILE only")
    from mpmkit.campaign import CampaignSettings

    drawn = {k: typed[k] for k in _DRAWN}
    if typed["spread"] is not None:
        drawn["spread"] = typed["spread"]
    settings = CampaignSettings(
        typed["cases"], typed["seed"], hours=hours, noise=noise, model=model, **drawn
    )
    out = {"settings": settings, "out": typed["out"], "progress": not typed["quiet"]}
    return out | {k: typed[k] for k in _RUN}


def case_study_lines(case) -> list[str]:
    """The closing lines of the paper's case study (`mpmkit.report.reproduce`): its time,
    the record lengths, experiment 3's verdicts and the report's path.

    Returns
    -------
    list of str
        The lines.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> case = NS(timings={"total": 25.8}, settings={"hours_dither": 60, "hours_step": 10},
    ...           excitation=None, report="results/report.html")
    >>> case_study_lines(case)[-1]
    'report: results/report.html'
    """
    lines = [
        f"case study done in {case.timings['total']:.1f} s "
        f"(PMR on {case.settings['hours_dither']:g} h of dither, partial correlation on "
        f"{case.settings['hours_step']:g} h around the JT step)"
    ]
    control = getattr(case, "control", None)
    if control is not None:
        s = control.score()
        lines.append(
            f"control relevance of the dither run: {s['right']}/{sum(s.values())} right, "
            f"{s['wrong']} wrong, {s['inconclusive']} inconclusive (against the true cost of "
            "each mismatch alone); the strict table above answers the paper's ±5 % question"
        )
    ex = case.excitation
    for key, label in (("paper", "paper dither"), ("design", "designed excitation")) * bool(ex):
        m, pred = ex["measured"][key], ex["predicted"][key]
        lines.append(
            f"experiment 3, {label}, {ex['hours']:g} h with realistic noise: "
            f"{m['right']}/{sum(m.values())} verdicts right, {m['wrong']} wrong "
            f"(predicted decidable: {pred['decidable']}/{pred['total']})"
        )
    return [*lines, f"report: {case.report}"]


def nonlinear_study_lines(study) -> list[str]:
    """The closing lines of the nonlinear case study: its time and the report's path.

    Returns
    -------
    list of str
        The lines.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> nonlinear_study_lines(NS(timings={"total": 3.0}, report="r.html"))
    ['nonlinear case study done in 3.0 s', 'report: r.html']
    """
    return [
        f"nonlinear case study done in {study.timings['total']:.1f} s",
        f"report: {study.report}",
    ]


def campaign_outcome(df, out: str) -> tuple[str, int]:
    """A campaign's table in words: its cases in the file ``out``, those with errors and
    the first error; and how many cases failed.

    Returns
    -------
    tuple of (str, int)
        The text and the number of failed cases.

    Examples
    --------
    >>> import pandas as pd
    >>> df = pd.DataFrame({"key": [1, 2], "case": [0, 1], "method": ["pmr", "pmr"],
    ...                    "error": [None, None]})
    >>> campaign_outcome(df, "c.parquet")
    ('2 cases in c.parquet (0 with errors)', 0)
    """
    if df.empty:
        return "0 cases", 0
    failed = df.loc[df["error"].notna()]
    errors = int(failed["key"].nunique())
    text = f"{df['key'].nunique()} cases in {out} ({errors} with errors)"
    if errors:
        first = failed[["case", "method", "error"]].iloc[0]
        text += f"\nfirst error: case {first['case']} {first['method']}: {first['error']}"
    return text, errors


def diagnosis_files(diag, data: str, files: Mapping, spec, tuning: dict | None) -> list[str]:
    """Write what a diagnosis of ``data`` was asked to write (``files``: ``json``,
    ``plot``, ``write_model`` paths or None, and ``force``): its JSON, its figures, the
    corrected model file (`write_corrected_model`).

    Returns
    -------
    list of str
        ``wrote …`` per file.

    Examples
    --------
    >>> diagnosis_files(None, "d.csv", {"json": None, "plot": None, "write_model": None,
    ...                                 "force": False}, None, None)
    []
    """
    from mpmkit.cases._resolve import write_corrected_model

    force, wrote = files["force"], []
    if files["json"] and files["json"] != "-":
        wrote.append(f"wrote {diag.save(files['json'], data=data, force=force)}")
    if files["plot"]:
        wrote += [f"wrote {p}" for p in diag.save_plots(files["plot"], force=force)]
    if files["write_model"]:
        ranked = getattr(diag, "control", None)
        ranking = [] if ranked is None else ranked.impact.ranking()
        order = [(c.output, c.input, c.recovery) for c in ranking]
        args = (files["write_model"], diag.pmr, spec, tuning, force, order)
        wrote.append(write_corrected_model(*args))
    return wrote
