"""A diagnosis of one record: PMR and/or partial correlation, with its JSON and its plots.

What ``mpmkit diagnose`` prints and writes, assembled here so the CLI only parses and
prints. (`Diagnosis` is a candidate to move into `mpmkit.detection`.)
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from mpmkit.data import Record
from mpmkit.detection import (
    MismatchWarning,
    PCCResult,
    PCCSettings,
    PMRResult,
    PMRSettings,
    comparison_summary,
    estimate_pmr,
    partial_correlation,
)
from mpmkit.errors import MpmkitError
from mpmkit.files import write_atomic, write_text_atomic
from mpmkit.simulation import closed_loop_null, scenario_from_meta

__all__ = ["Diagnosis", "diagnose_record", "true_ratio_of"]

Method = Literal["pmr", "pcc", "both"]


def true_ratio_of(result: PMRResult, record: Record) -> np.ndarray | None:
    """Analytic Π(ω) when the record says which scenario made it and the model is its own."""
    scenario = scenario_from_meta(record.meta)
    if scenario is None:
        return None
    try:
        return scenario.true_ratio(record.model, result.omega)
    except MpmkitError:
        return None


@dataclass
class Diagnosis:
    """The results of `diagnose_record`; ``warnings``: what the estimators warned of."""

    record: Record
    pmr: PMRResult | None = None
    pcc: PCCResult | None = None
    warnings: list[str] = field(default_factory=list)

    def summaries(self) -> list:
        """The tables to show: the side-by-side comparison (both methods), then each."""
        out = []
        if self.pmr is not None and self.pcc is not None:
            out.append(comparison_summary(self.pmr, self.pcc))
        out += [r.summary() for r in (self.pmr, self.pcc) if r is not None]
        return out

    def _repr_html_(self) -> str:
        return "".join(s.as_html() for s in self.summaries())

    def all_warnings(self) -> list[str]:
        """Every warning once: the diagnosis's (`warnings`: the data's gaps and resampling
        first, then the estimators' mismatch warnings) and each method's."""
        seen: list[str] = []
        for notes in [self.warnings] + [list(r.warnings) for r in (self.pmr, self.pcc) if r]:
            seen += [n for n in notes if n not in seen]
        return seen

    def to_dict(self, data: str | None = None) -> dict:
        """JSON-ready: one method's ``to_dict``, or ``{"pmr": …, "pcc": …}`` for both; with
        ``data``, the data file's name. ``warnings`` holds `all_warnings`."""
        if self.pmr is not None and self.pcc is not None:
            doc = {"pmr": self.pmr.to_dict(), "pcc": self.pcc.to_dict()}
        else:
            doc = (self.pmr or self.pcc).to_dict()
        doc["warnings"] = self.all_warnings()
        if data is not None:
            doc["data"] = data
        return doc

    def to_json(self, data: str | None = None) -> str:
        return json.dumps(self.to_dict(data), indent=2) + "\n"

    def save(self, path: str | Path, data: str | None = None, force: bool = True) -> Path:
        """Write `to_json` to ``path`` (whole or not at all)."""
        return write_text_atomic(path, self.to_json(data), force)

    def plots(self, path: str | Path) -> list[tuple[object, Path]]:
        """(figure, file) pairs: M(ω) at ``path`` and ΔP(ω) beside it (``-phase``) for PMR,
        the partial correlations at ``path`` (or beside it as ``-pcc`` with PMR)."""
        out = Path(path)
        suffix = out.suffix or ".png"
        figures: list[tuple[object, Path]] = []
        if self.pmr is not None:
            truth = true_ratio_of(self.pmr, self.record)
            phase = out.with_name(out.stem + "-phase" + suffix)
            figures += [
                (self.pmr.plot("magnitude", truth=truth), out),
                (self.pmr.plot("phase", truth=truth), phase),
            ]
        if self.pcc is not None:
            where = out if self.pmr is None else out.with_name(out.stem + "-pcc" + suffix)
            figures.append((self.pcc.plot(), where))
        return figures

    def save_plots(self, path: str | Path, dpi: int = 110, force: bool = True) -> list[Path]:
        """Write `plots` (each whole or not at all); the format follows the suffix."""
        written = []
        for fig, where in self.plots(path):
            fmt = where.suffix.lstrip(".").lower() or "png"
            write_atomic(where, lambda tmp, f=fig, m=fmt: f.savefig(tmp, dpi=dpi, format=m), force)
            written.append(where)
        return written


def diagnose_record(
    record: Record,
    method: Method = "pmr",
    pmr_settings: PMRSettings | None = None,
    pcc_settings: PCCSettings | None = None,
) -> Diagnosis:
    """Run the chosen method(s) on ``record``; mismatch warnings are collected, not shown."""
    diag = Diagnosis(record)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MismatchWarning)
        if method in ("pmr", "both"):
            diag.pmr = estimate_pmr(record, pmr_settings or PMRSettings())
        if method in ("pcc", "both"):
            diag.pcc = partial_correlation(
                record, pcc_settings or PCCSettings(), null=closed_loop_null
            )
    source = record.meta.get("source")
    notes = [f"{source}: {n}" if source else n for n in record.meta.get("data_notes", [])]
    diag.warnings = notes + [str(w.message) for w in caught]
    return diag
