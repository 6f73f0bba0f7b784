"""A diagnosis of one record: PMR and/or partial correlation, with its JSON and its plots.

What ``mpmkit diagnose`` prints and writes, assembled here so the CLI only parses and
prints: `diagnose` (also ``mpmkit.diagnose``) reads or takes a record and runs the chosen
method(s), the partial correlation against the closed-loop null the simulator makes
(`mpmkit.simulation.closed_loop_null`); `Diagnosis` holds the results.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from mpmkit._bands import apply_bands, bands_of
from mpmkit._json import dumps
from mpmkit.control import MPCTuning, model_tuning
from mpmkit.data import Record, read_record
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
from mpmkit.errors import MpmkitError, SettingsError
from mpmkit.files import write_atomic, write_text_atomic
from mpmkit.models import ModelSpec, ProcessModel, load_model
from mpmkit.simulation import closed_loop_null, scenario_from_meta

if TYPE_CHECKING:
    from mpmkit.relevance import ControlAnswer, OperatingProfile

__all__ = [
    "TOLERANCES",
    "Diagnosis",
    "Question",
    "add_model_tuning",
    "diagnose",
    "diagnose_record",
    "true_ratio_of",
]

Method = Literal["pmr", "pcc", "both"]
Tolerance = Literal["control", "strict"]

#: ``control``: each channel's bands from what the mismatch costs the MPC
#: (`mpmkit.relevance.control_tolerances`); ``strict``: the paper's ±5 % / ±0.3 sample.
TOLERANCES = ("control", "strict")


@dataclass(frozen=True)
class Question:
    """The question a diagnosis answers.

    Parameters
    ----------
    tolerance : {"control", "strict"}
        ``control`` (default): each channel's gain, dynamics and delay words are judged
        against the bands at which the MPC's cost rises by ``performance_loss``
        (`mpmkit.relevance.control_tolerances`, for the record's tuning), and the
        diagnosis says what each fitted mismatch costs (`Diagnosis.control`). ``strict``:
        the PMR settings' tolerances (±5 % / ±0.3 sample), no cost.
    performance_loss : float, optional
        The cost rise that matters (default 0.1: +10 %).
    profile : OperatingProfile, optional
        The set-point changes the loop is meant to handle
        (default: `mpmkit.relevance.OperatingProfile`'s).
    bands : dict, optional
        The user's own bands, (output, input) → {``gain``, ``time_constant``, ``delay``,
        ``plant_pole``: band} (`mpmkit._bands.bands_of`): they replace what they name of
        the control-relevant or strict band of that channel.

    Examples
    --------
    >>> Question().tolerance, Question("strict").performance_loss
    ('control', None)
    """

    tolerance: Tolerance = "control"
    performance_loss: float | None = None
    profile: OperatingProfile | None = None
    bands: dict | None = None

    def __post_init__(self) -> None:
        if self.tolerance not in TOLERANCES:
            raise SettingsError(
                f"tolerance={self.tolerance!r} must be one of {', '.join(TOLERANCES)}",
                parameter="tolerance",
            )


def true_ratio_of(result: PMRResult, record: Record) -> np.ndarray | None:
    """Analytic Π(ω) when the record says which scenario made it and the model is its own.

    Returns
    -------
    (n_out, n_in, n_freq) complex array or None
        The true plant-model ratio at ``result.omega``, or None when the record does not
        name its scenario or the scenario does not fit the model.

    Examples
    --------
    >>> import mpmkit
    >>> rec = mpmkit.simulate(mpmkit.models.wood_berry(), "none", "step", hours=5)
    >>> d = diagnose(rec, method="pmr")
    >>> float(abs(true_ratio_of(d.pmr, rec)).max())
    1.0
    """
    scenario = scenario_from_meta(record.meta)
    if scenario is None:
        return None
    try:
        return scenario.true_ratio(record.model, result.omega)
    except MpmkitError:
        return None


@dataclass
class Diagnosis:
    """The results of `diagnose`: one record's PMR and/or partial correlation.

    Parameters
    ----------
    record : Record
        The record diagnosed.
    pmr : PMRResult or None
        The plant-model ratio estimate, when asked for.
    pcc : PCCResult or None
        The partial correlation analysis, when asked for.
    warnings : list of str
        What the data and the estimators warned of (`all_warnings` adds each method's).

    Examples
    --------
    >>> import mpmkit
    >>> rec = mpmkit.simulate(mpmkit.models.wood_berry(), "none", "step", hours=5)
    >>> d = diagnose(rec, method="pcc")
    >>> d.pmr is None, sorted(d.to_dict())[:2]
    (True, ['channels', 'confidence'])
    """

    record: Record
    pmr: PMRResult | None = None
    pcc: PCCResult | None = None
    warnings: list[str] = field(default_factory=list)
    control: ControlAnswer | None = None

    def summaries(self) -> list:
        """The tables to show: the control-relevant answer first (with the control
        tolerances), the side-by-side comparison (both methods), then each method's."""
        out = [] if self.control is None else [self.control.summary()]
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
        if self.control is not None:
            pmr = doc.get("pmr", doc)
            for c in pmr["channels"]:
                c["control"] = self.control.channel_dict(c["output"], c["input"])
            doc["control"] = self.control.to_dict()
        doc["warnings"] = self.all_warnings()
        if data is not None:
            doc["data"] = data
        return doc

    def to_json(self, data: str | None = None) -> str:
        return dumps(self.to_dict(data), indent=2) + "\n"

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
    question: Question | None = None,
) -> Diagnosis:
    """Run the chosen method(s) on ``record``; mismatch warnings are collected, not shown.

    Parameters
    ----------
    record : Record
        Recorded closed-loop data with the model to judge them against.
    method : {"pmr", "pcc", "both"}
        The plant-model ratio, partial correlation, or both.
    pmr_settings, pcc_settings : PMRSettings, PCCSettings, optional
        Each method's settings (default: their defaults).
    question : Question, optional
        The question the verdicts answer (default `Question()`: the control-relevant
        bands and what each mismatch costs).

    Returns
    -------
    Diagnosis
        The results, with the data's notes and the estimators' warnings.

    Examples
    --------
    >>> import mpmkit
    >>> rec = mpmkit.simulate(mpmkit.models.wood_berry(), "none", "step", hours=5)
    >>> diagnose_record(rec, "pcc").pcc.verdict.tolist()
    [['no', 'no'], ['no', 'no']]
    """
    q = question or Question()
    diag = Diagnosis(record)
    settings = pmr_settings or PMRSettings()
    control = None
    if q.tolerance == "control" and method in ("pmr", "both"):
        control = _control_table(record, q.performance_loss, q.profile)
        settings = dataclasses.replace(
            settings, tolerances=control[0].tolerances(settings.tolerances)
        )
    if q.bands:
        tol = apply_bands(settings.tolerances, q.bands, record.model)
        settings = dataclasses.replace(settings, tolerances=tol)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MismatchWarning)
        if method in ("pmr", "both"):
            diag.pmr = estimate_pmr(record, settings)
        if method in ("pcc", "both"):
            diag.pcc = partial_correlation(
                record, pcc_settings or PCCSettings(), null=closed_loop_null
            )
    source = record.meta.get("source")
    notes = [f"{source}: {n}" if source else n for n in record.meta.get("data_notes", [])]
    diag.warnings = notes + [str(w.message) for w in caught]
    if control is not None:
        from mpmkit.relevance import control_answer

        table, tuning, where = control
        pmr = diag.pmr
        diag.control = control_answer(
            table, pmr.fits, pmr.rows, record.model, tuning, where, q.profile
        )
        if where == "defaults":
            diag.warnings.append(
                "the record names no MPC tuning: the control-relevant tolerances and costs "
                "are those of the default tuning (give the model file's [mpc])"
            )
    return diag


def _control_table(record: Record, loss: float | None, profile):
    """The record's control-relevant tolerance table, its MPC tuning and where that came from."""
    from mpmkit.relevance import DEFAULT_PERFORMANCE_LOSS, control_tolerances

    tuning = record.tuning or MPCTuning()
    where = "defaults" if record.tuning is None else (record.tuning_source or "record")
    loss = DEFAULT_PERFORMANCE_LOSS if loss is None else loss
    return control_tolerances(record.model, tuning, profile, loss), tuning, where


def diagnose(
    record: Record | str | Path,
    model: ProcessModel | ModelSpec | str | Path | None = None,
    method: Method = "pmr",
    *,
    pmr_settings: PMRSettings | None = None,
    pcc_settings: PCCSettings | None = None,
    question: Question | None = None,
) -> Diagnosis:
    """Diagnose model-plant mismatch in closed-loop data: PMR, partial correlation or both.

    Partial correlation is tested against the closed-loop null the simulator makes (the
    model as its own plant under the record's MPC tuning, `mpmkit.simulation.closed_loop_null`)
    when the data are noisy and the record has its set-points and tuning.

    Parameters
    ----------
    record : Record or path
        Recorded data, or a data file (`mpmkit.read_record`: CSV or Parquet).
    model : ProcessModel, ModelSpec, str or path, optional
        The controller's model to judge the data against: a model, a model file (or its
        name, ``"mill"``) whose ``[columns]`` map a data file's tags and whose ``[mpc]`` is
        the tuning of a record that carries none, as ``mpmkit diagnose --model`` reads it.
        Default: the record's (or the model stored in the file). Its MVs and CVs must be
        the record's.
    method : {"pmr", "pcc", "both"}
        The plant-model ratio (paper §3), partial correlation (paper §4), or both.
    pmr_settings : PMRSettings, optional
        Settings of the PMR estimate (`mpmkit.detection.PMRSettings`).
    pcc_settings : PCCSettings, optional
        Settings of the partial correlation (`mpmkit.detection.PCCSettings`).
    question : Question, optional
        The question the verdicts answer (default: the control-relevant bands at +10 % of
        the MPC's cost, and what each mismatch costs); a model file's ``[[tolerance]]``
        bands are used unless the question gives ``bands``.

    Returns
    -------
    Diagnosis
        The results per method, their summaries, JSON and plots.

    Examples
    --------
    >>> import mpmkit
    >>> rec = mpmkit.simulate(mpmkit.models.wood_berry(), "none", "step", hours=5)
    >>> d = mpmkit.diagnose(rec, method="pcc")
    >>> [(c["output"], c["input"], c["mismatch"]) for c in d.pcc.channels()][:2]
    [('XD', 'R', 'no'), ('XD', 'S', 'no')]
    """
    if method not in ("pmr", "pcc", "both"):
        raise SettingsError(
            f"method={method!r} must be 'pmr', 'pcc' or 'both'", parameter="method"
        )
    spec = load_model(model) if isinstance(model, str | Path) else model
    if isinstance(spec, ModelSpec):
        model = spec.model
    if not isinstance(record, Record):
        columns = spec.columns if isinstance(spec, ModelSpec) else None
        record = read_record(record, model=model, default_columns=columns)
    elif model is not None and model is not record.model:
        _check_same_variables(record.model, model)
        record = dataclasses.replace(record, model=model)
    if isinstance(spec, ModelSpec):
        record = add_model_tuning(record, spec)
    q = question or Question()
    if q.bands is None and isinstance(spec, ModelSpec):
        q = dataclasses.replace(q, bands=bands_of(spec))
    return diagnose_record(record, method, pmr_settings, pcc_settings, q)


def add_model_tuning(record: Record, spec: ModelSpec | None) -> Record:
    """A record without a controller's tuning (a historian export) with the model file's
    ``[mpc]``; a file without one gives the defaults, marked as a guess
    (``tuning_source="defaults"``), which the partial correlation's closed-loop null needs
    not.

    Returns
    -------
    Record
        ``record`` itself when it has a tuning or there is no model file, else a copy with
        ``tuning`` and ``tuning_source`` set.

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> add_model_tuning(NS(tuning=None), None).tuning is None
    True
    """
    if spec is None or record.tuning is not None:
        return record
    source = "model file" if spec.mpc else "defaults"
    return dataclasses.replace(record, tuning=model_tuning(spec), tuning_source=source)


def _check_same_variables(have: ProcessModel, given: ProcessModel) -> None:
    """A model given for a record must name the record's MVs and CVs, in its order."""
    for kind, a, b in (
        ("MVs", have.input_names, given.input_names),
        ("CVs", have.output_names, given.output_names),
    ):
        if tuple(a) != tuple(b):
            raise SettingsError(
                f"model {given.name!r} has {kind} {', '.join(b)}; the record has "
                f"{', '.join(a)} (model {have.name!r})",
                parameter="model",
            )
