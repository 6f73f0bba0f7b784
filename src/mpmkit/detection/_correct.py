"""Re-identification: the model with every mismatched channel updated from the data.

The diagnosis fits, per channel, the plant as an element of the model's own form
(paper eq. 11) and judges its static gain, time constant and delay. For each channel whose
verdict is ``yes`` the corrected model takes the fitted value of every parameter the data
decided (a direction: ``higher``, ``lower``, ``inverted``, ``faster``, ``slower``,
``longer``, ``shorter``) and keeps the model's value of the others, whose fitted values
are no better than the model's; every other channel is kept. For an integrating channel
the gain is the integrator gain and the pole is only taken when it is ``faster``.
"""

from __future__ import annotations

from mpmkit.detection._result import PMRResult
from mpmkit.models import Element, ProcessModel, model_to_toml
from mpmkit.verdicts import UNDECIDED, YES

__all__ = ["corrected_model", "corrected_model_toml"]


def _fitted(e: Element, fit) -> Element:
    """The model's element with the decided parameters taken from the fit (a sum of
    elements keeps its shape: `Element.mismatched`)."""
    gain = fit.gain.verdict not in UNDECIDED
    dyn = fit.dynamics.verdict not in UNDECIDED
    dtheta = fit.dtheta if fit.delay.verdict not in UNDECIDED else 0.0
    alpha = fit.alpha_p if dyn else e.alpha
    if fit.integrating:
        return e.mismatched(fit.rho if gain else 1.0, alpha, dtheta, integrating=True)
    # K_p/K_m = ρ α_m/α_p: the ρ that gives the decided gain ratio (or 1) at the pole kept
    ratio = fit.gain.estimate if gain else 1.0
    return e.mismatched(ratio * alpha / e.alpha, alpha, dtheta, integrating=False)


def corrected_model(result: PMRResult) -> tuple[ProcessModel, list[tuple[int, int]]]:
    """The model with each channel diagnosed ``yes`` updated in the parameters decided.

    Returns
    -------
    (ProcessModel, list of (i, j))
        The corrected model and the channels that were replaced.

    Examples
    --------
    >>> import warnings
    >>> import mpmkit
    >>> from mpmkit.detection import estimate_pmr
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0)
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     result = estimate_pmr(record)
    >>> new, changed = corrected_model(result)
    >>> changed
    [(0, 0), (1, 0), (1, 1)]
    >>> record.model.G[1, 0].theta, new.G[1, 0].theta  # XB/R: the delay 2 min longer
    (7.0, 9.0)
    """
    model = result.model
    changed: list[tuple[int, int]] = []

    def change(i: int, j: int, e: Element) -> Element:
        fit = result.fits[i][j]
        if fit is None or fit.mismatch != YES:
            return e
        changed.append((i, j))
        return _fitted(e, fit)

    new = model.with_G(model.G.map(change), name=model.name)
    return new, changed


def corrected_model_toml(
    result: PMRResult,
    mpc: dict | None = None,
    columns: dict[str, str] | None = None,
    forms: dict[str, str] | None = None,
) -> str:
    """`corrected_model` as a model file, each replaced element with its intervals as comments.

    ``mpc``, ``columns`` and ``forms`` are those of the model file diagnosed (its ``[mpc]``,
    its tag map, the form each element was written in), so the file written reads like
    the one given.

    Returns
    -------
    str
        The TOML text of the corrected model (`model_to_toml`), a comment with the
        estimate, verdict and interval of each parameter above each replaced element.

    Examples
    --------
    >>> import warnings
    >>> import mpmkit
    >>> from mpmkit.detection import estimate_pmr
    >>> record = mpmkit.simulate(mpmkit.models.wood_berry(), hours=8, seed=0)
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     result = estimate_pmr(record)
    >>> text = corrected_model_toml(result)
    >>> text.count("# re-identified from data")
    3
    >>> print(text.split("[[element]]")[1].splitlines()[2])  # XD/R
    #   gain higher 1.3 [1.3, 1.3]
    """
    new, changed = corrected_model(result)
    text = model_to_toml(new, mpc=mpc, columns=columns, forms=forms).splitlines()
    out: list[str] = []
    k = -1
    # one [[element]] table per part: a sum's parts follow one another, and its comment
    # goes with its first
    tables = [(i, j, r) for i, j, e in new.G if e is not None for r in range(len(e.parts))]
    for line in text:
        out.append(line)
        if line.strip() != "[[element]]":
            continue
        k += 1
        i, j, part = tables[k]
        if (i, j) not in changed or part > 0:
            continue
        f = result.fits[i][j]
        unit = new.time_unit
        out += [
            f"# re-identified from data, decided parameters only ({result.estimator} estimate, "
            f"{result.settings.tolerances.confidence:.0%} intervals, plant/model):",
            f"#   gain {f.gain.verdict} {f.gain.estimate:.4g} [{f.gain.ci[0]:.4g}, "
            f"{f.gain.ci[1]:.4g}]",
            f"#   dynamics {f.dynamics.verdict} {f.dynamics.estimate:.4g} "
            f"[{f.dynamics.ci[0]:.4g}, {f.dynamics.ci[1]:.4g}]"
            + (f" (plant pole, 1/{unit})" if f.integrating else " (τ_p/τ_m)"),
            f"#   delay {f.delay.verdict} {f.delay.estimate:+.4g} {unit} "
            f"[{f.delay.ci[0]:+.4g}, {f.delay.ci[1]:+.4g}]",
        ]
    return "\n".join(out) + "\n"
