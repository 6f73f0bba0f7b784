"""How often is each method right? Rates, ROC and accuracy tables of a campaign file."""

from __future__ import annotations

import base64
import html
import io
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from mpmkit.campaign._store import read_campaign
from mpmkit.detection import Summary
from mpmkit.errors import DataError
from mpmkit.files import DATA_BYTES, check_input

__all__ = ["CampaignReport", "campaign_report"]

PARTS = ("gain", "dynamics", "delay")
_SCORE_NOTE = (
    "ROC score: for PMR the largest Wald statistic of the three fitted parameters against "
    "'no change'; for partial correlation |mean| over its standard error."
)


def _long(df: pd.DataFrame) -> pd.DataFrame:
    """One row per case × method × channel (from the wide campaign rows)."""
    ok = df[df["error"].isna()]
    channels = sorted({c.split(".")[0] for c in ok.columns if c.endswith(".truth_mismatch")})
    frames = []
    for ch in channels:
        cols = [c for c in ok.columns if c.startswith(ch + ".")]
        part = ok[["key", "case", "hours", "noise", "method", *cols]].copy()
        part.columns = [c.split(".", 1)[1] if c.startswith(ch + ".") else c for c in part.columns]
        part["channel"] = ch
        frames.append(part)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _rate(mask: pd.Series) -> float:
    return float(mask.mean()) if len(mask) else float("nan")


def _roc(scores: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """FPR and TPR as the threshold sweeps over the scores; AUC by the trapezoid rule."""
    if truth.all() or not truth.any():
        return np.array([0.0, 1.0]), np.array([0.0, 1.0]), float("nan")
    order = np.argsort(-scores, kind="stable")
    t = truth[order]
    tpr = np.r_[0.0, np.cumsum(t) / t.sum()]
    fpr = np.r_[0.0, np.cumsum(~t) / (~t).sum()]
    return fpr, tpr, float(np.trapezoid(tpr, fpr))


@dataclass(frozen=True)
class CampaignReport:
    """Tables and curves of one campaign file.

    Examples
    --------
    >>> t = Summary("Campaign overview", ("method", "detection rate"), (("PMR", "1.000"),))
    >>> report = CampaignReport(t, t, t, {}, n_cases=1, n_errors=0, models=("wood-berry",))
    >>> print(report.plant_text())
    plant: the wood-berry model with a drawn mismatch of its channels (truth: the analytic
    ratios); PMR excitation: dither
    """

    overview: Summary
    directions: Summary
    by_condition: Summary
    roc: dict[str, tuple[np.ndarray, np.ndarray, float]]
    n_cases: int
    n_errors: int
    #: What the plant of the cases was: "model" (the mill with a drawn mismatch) or a
    #: nonlinear plant's name.
    plants: tuple[str, ...] = ("model",)
    excitations: tuple[str, ...] = ("dither",)
    #: The controllers' models (a file written before models were recorded: the mill).
    models: tuple[str, ...] = ("mill",)

    def summary(self) -> Summary:
        """The overview table (rates per method), what the plant was as its first note.

        Returns
        -------
        Summary
            The table type of every result's ``summary()``: ``as_text``, ``as_html``,
            ``as_csv``; `as_text` of the report holds the other tables too.

        Examples
        --------
        >>> t = Summary("Campaign overview", ("method", "detection rate"), (("PMR", "1.000"),))
        >>> s = CampaignReport(t, t, t, {}, n_cases=1, n_errors=0).summary()
        >>> print(s.as_text().splitlines()[3])
        PMR     1.000
        >>> s.notes[0].startswith("plant: the mill model with a drawn mismatch")
        True
        """
        first = self.overview
        return replace(first, notes=(self.plant_text(), *first.notes))

    def _repr_html_(self) -> str:
        return self.as_html()

    def plant_text(self) -> str:
        """One line: what the plant was, what the truth is, and the PMR runs' excitation."""
        exc = f"; PMR excitation: {', '.join(self.excitations)}"
        if self.plants == ("model",):
            draw = "eq. 18's uncertainty" if self.models == ("mill",) else "its channels"
            return (
                f"plant: the {', '.join(self.models)} model with a drawn mismatch of {draw} "
                "(truth: the analytic ratios)" + exc
            )
        return (
            f"plant: {', '.join(self.plants)} with a drawn physical change "
            "(truth: the circuit re-linearised at its new operating point)" + exc
        )

    def as_text(self) -> str:
        return "\n\n".join(
            [self.plant_text()]
            + [s.as_text() for s in (self.overview, self.directions, self.by_condition)]
        )

    def plot(self):
        from matplotlib.figure import Figure  # not pyplot: no backend chosen or forced

        fig = Figure(figsize=(5, 4.5))
        ax = fig.subplots()
        for method, (fpr, tpr, auc) in self.roc.items():
            ax.plot(fpr, tpr, lw=1.5, label=f"{method.upper()} (AUC {auc:.3f})")
        ax.plot([0, 1], [0, 1], color="0.6", lw=0.8, ls=":")
        ax.set_xlabel("false-alarm rate [-]")
        ax.set_ylabel("detection rate [-]")
        ax.set_title("Channel-level ROC over the decision threshold", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        return fig

    def as_html(self) -> str:
        buf = io.BytesIO()
        self.plot().savefig(buf, format="png", dpi=100)
        img = base64.b64encode(buf.getvalue()).decode("ascii")
        body = "".join(s.as_html() for s in (self.overview, self.directions, self.by_condition))
        return (
            "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            "<title>mpmkit campaign report</title><style>body{font-family:system-ui,sans-serif;"
            "max-width:1000px;margin:2em auto}table{border-collapse:collapse;margin:1em 0}"
            "td,th{border:1px solid #ccc;padding:.2em .5em}caption{font-weight:600;"
            "text-align:left}</style></head><body><h1>Monte Carlo campaign</h1>"
            f"<p>{self.n_cases} cases, {self.n_errors} with errors; "
            f"{html.escape(self.plant_text())}.</p>{body}"
            f"<img alt='ROC curves' src='data:image/png;base64,{img}'>"
            f"<p>{html.escape(_SCORE_NOTE)}</p>"
            "</body></html>"
        )


def report_file(path: str | Path) -> CampaignReport:
    """`campaign_report` of the campaign file ``path`` (merged file and unfinished parts).

    Returns
    -------
    CampaignReport
        The report of every row the file and its parts hold; `DataError` when none.

    Examples
    --------
    >>> import tempfile
    >>> from mpmkit.campaign import CampaignSettings, run_campaign
    >>> from mpmkit.models import wood_berry
    >>> settings = CampaignSettings(2, seed=1, hours=(6.0,), model=wood_berry())
    >>> out = Path(tempfile.mkdtemp()) / "wb.parquet"
    >>> _ = run_campaign(settings, out, workers=1, progress=False)
    >>> report_file(out).n_cases
    2
    """
    path = check_input(path, "campaign", DataError, DATA_BYTES)
    df = read_campaign(path)
    if df.empty:
        raise DataError(f"{path}: no campaign rows")
    return campaign_report(df)


def _overview(long: pd.DataFrame) -> tuple[Summary, dict]:
    """Channel-level rates per method, and each method's ROC."""
    rows = []
    roc = {}
    for method, g in long.groupby("method", sort=False):
        pos = g["truth_mismatch"] == "yes"
        yes = g["mismatch"] == "yes"
        # isolation: the flagged set of channels equals the truly mismatched set
        per_case = g.groupby("key").apply(
            lambda c: bool(((c["mismatch"] == "yes") == (c["truth_mismatch"] == "yes")).all()),
            include_groups=False,
        )
        rows.append(
            (
                method.upper(),
                f"{_rate(yes[pos]):.3f}",
                f"{_rate(yes[~pos]):.3f}",
                f"{_rate(g['mismatch'][pos] == 'inconclusive'):.3f}",
                f"{per_case.mean():.3f}",
                f"{int(pos.sum())} / {int((~pos).sum())}",
            )
        )
        roc[method] = _roc(g["score"].fillna(0).to_numpy(float), pos.to_numpy())
    overview = Summary(
        title="Channel-level rates per method",
        header=(
            "method",
            "detection",
            "false alarm",
            "inconclusive (true yes)",
            "isolation (case)",
            "channels yes / no",
        ),
        rows=tuple(rows),
        notes=(
            "detection: share of truly mismatched channels said 'yes'; false alarm: share of "
            "exact channels said 'yes'; isolation: share of cases whose flagged set equals "
            "the true set.",
            "AUC of the ROC: " + ", ".join(f"{m.upper()} {v[2]:.3f}" for m, v in roc.items()),
        ),
    )
    return overview, roc


def _directions(long: pd.DataFrame) -> Summary:
    """PMR: share of right, wrong and inconclusive directions per parameter kind, under the
    strict tolerances and (``pmr-control``) under the control-relevant bands."""
    drows = []
    for method, part in ((m, p) for m in ("pmr", "pmr-control") for p in PARTS):
        pmr = long[long["method"] == method]
        if pmr.empty or f"truth_{part}" not in pmr:
            continue
        t = pmr[f"truth_{part}"]
        has_dir = t.notna() & (t != "none")
        v = pmr[part]
        wrong = (v != t) & (v != "inconclusive") & (v != "none")
        drows.append(
            (
                method.upper(),
                part,
                str(int(has_dir.sum())),
                f"{_rate(v[has_dir] == t[has_dir]):.3f}",
                f"{_rate(wrong[has_dir]):.3f}",
                f"{_rate(v[has_dir] == 'inconclusive'):.3f}",
                f"{_rate(v[t == 'none'] == 'none'):.3f}",
            )
        )
    directions = Summary(
        title="PMR direction accuracy per parameter kind",
        header=(
            "method",
            "parameter",
            "channels with a change",
            "right direction",
            "wrong direction",
            "inconclusive",
            "'none' right when unchanged",
        ),
        rows=tuple(drows),
        notes=(
            "PMR: the strict tolerances (±5 % gain and time constant, ±0.3 sample delay), "
            "any change a direction; PMR-CONTROL: each channel's control-relevant band "
            "(the MPC's cost rise of 10 %), a change within its band 'none'.",
        ),
    )
    return directions


def _by_condition(long: pd.DataFrame) -> Summary:
    """Detection and false-alarm rates per method, data length and noise."""
    crows = []
    for (method, hours, noise), g in long.groupby(["method", "hours", "noise"], sort=True):
        pos = g["truth_mismatch"] == "yes"
        yes = g["mismatch"] == "yes"
        crows.append(
            (
                method.upper(),
                f"{hours:g}",
                noise,
                str(g["key"].nunique()),
                f"{_rate(yes[pos]):.3f}",
                f"{_rate(yes[~pos]):.3f}",
            )
        )
    by_condition = Summary(
        title="Rates against data length and noise",
        header=("method", "length (h)", "noise", "cases", "detection", "false alarm"),
        rows=tuple(crows),
    )
    return by_condition


def campaign_report(df: pd.DataFrame) -> CampaignReport:
    """Per method: detection, false-alarm, inconclusive and isolation rates, direction
    accuracy per parameter (PMR), ROC over the decision threshold, and the same against
    data length and noise.

    Returns
    -------
    CampaignReport
        The overview, direction and by-condition tables, the ROC per method and the counts
        of cases and of cases with an error.

    Examples
    --------
    >>> from mpmkit.campaign import CampaignSettings, plan, run_case
    >>> from mpmkit.models import wood_berry
    >>> settings = CampaignSettings(2, seed=1, hours=(6.0,), model=wood_berry(), null_share=0.0)
    >>> report = campaign_report(pd.DataFrame(run_case(plan(settings)[1])))
    >>> report.n_cases, report.n_errors, report.models
    (1, 0, ('wood-berry',))
    >>> [row[0] for row in report.overview.rows]
    ['PMR', 'PMR-CONTROL', 'PCC']
    """
    if df.empty:
        raise DataError("the campaign file has no rows")
    n_cases = df["key"].nunique()
    n_err = int(df.loc[df["error"].notna(), "key"].nunique())
    long = _long(df)
    overview, roc = _overview(long)
    plants = tuple(sorted(df["plant"].dropna().unique())) if "plant" in df else ("model",)
    exc = tuple(sorted(df["excitation"].dropna().unique())) if "excitation" in df else ()
    models = tuple(sorted(df["model"].dropna().unique())) if "model" in df else ()
    return CampaignReport(
        overview,
        _directions(long),
        _by_condition(long),
        roc,
        n_cases,
        n_err,
        plants or ("model",),
        exc or ("dither",),
        models or ("mill",),
    )
