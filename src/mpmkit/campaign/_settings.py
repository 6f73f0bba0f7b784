"""What a campaign is: its cases, seed, run lengths, noise and draw (`CampaignSettings`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mpmkit.errors import SettingsError
from mpmkit.models import ProcessModel, mill
from mpmkit.simulation import check_seed, plant_model

__all__ = ["EXCITATIONS", "GENERIC_SPREAD", "CampaignSettings", "check_campaign"]

#: Relative spread of a generic model's drawn gain and time-constant changes (`draw_generic`).
GENERIC_SPREAD = 0.2
#: Set-point excitations of a campaign's PMR runs.
EXCITATIONS = ("dither", "prbs")


@dataclass(frozen=True)
class CampaignSettings:
    """The cases of a Monte Carlo campaign: how many, and how each is drawn and run.

    Case k draws its scenario from (``seed``, k) and its length from ``hours`` in turn, so
    case k is the same in every run; everything here but ``n_cases`` is the campaign's
    signature (a rerun with more cases extends the same campaign).

    Parameters
    ----------
    n_cases, seed : int
        Number of cases and the campaign seed.
    hours : sequence of float
        Run lengths; case k uses ``hours[k % len(hours)]``.
    noise : dict, optional
        Measurement-noise σ per CV for every case.
    null_share : float
        Share of null cases (plant = model).
    plant : str, optional
        A nonlinear plant (``"nonlinear-mill"``): each case is a random physical change of
        it under its model (``mill-2013``), scored against the re-linearised truth.
    excitation : {"dither", "prbs"}
        Set-point excitation of every case's PMR run (the paper's white dither, or a PRBS
        of the same amplitude held 6 samples).
    model : ProcessModel, optional
        A model other than the mill (a model file's, `ModelSpec.tuned_model`, so its
        ``[mpc]`` tunes the runs): each case is a random change of its channels
        (`draw_generic`), scored against the analytic truth. Run lengths stay in hours.
    spread : float
        Relative size of a generic model's drawn gain and time-constant changes.

    Examples
    --------
    >>> s = CampaignSettings(100, seed=7, hours=(12.0, 24.0))
    >>> s.hours_of(3), s.null_share
    (24.0, 0.2)
    """

    n_cases: int
    seed: int
    hours: Sequence[float] = (60.0,)
    noise: dict[str, float] | None = None
    null_share: float = 0.2
    plant: str | None = None
    excitation: str = "dither"
    model: ProcessModel | None = None
    spread: float = GENERIC_SPREAD

    def hours_of(self, case: int) -> float:
        """The run length of case number ``case``.

        Returns
        -------
        float
            ``hours[case % len(hours)]``.

        Examples
        --------
        >>> CampaignSettings(4, seed=0, hours=(1.0, 2.0)).hours_of(1)
        2.0
        """
        return self.hours[case % len(self.hours)]


def check_campaign(settings: CampaignSettings) -> None:
    """`SettingsError` naming the first bad setting of a campaign (its excitation aside).

    Returns
    -------
    None
        The settings are good.

    Examples
    --------
    >>> check_campaign(CampaignSettings(0, seed=1))
    Traceback (most recent call last):
    ...
    mpmkit.errors.SettingsError: n_cases=0: need a whole number of cases from 1 to 1,000,000
    """
    s = settings
    n_cases, hours, model, spread = s.n_cases, s.hours, s.model, s.spread
    if isinstance(n_cases, bool) or not isinstance(n_cases, int) or not 1 <= n_cases <= 10**6:
        raise SettingsError(
            f"n_cases={n_cases!r}: need a whole number of cases from 1 to 1,000,000",
            parameter="n_cases",
        )
    check_seed(s.seed)
    if not hours or any(not (math.isfinite(h) and 0 < h <= 24 * 365) for h in hours):
        raise SettingsError(
            f"hours={list(hours)}: run lengths must be finite, > 0 and at most a year (8760 h)",
            parameter="hours",
        )
    if model is not None and s.plant is not None:
        raise SettingsError(
            f"model={model.name!r} with plant={s.plant!r}: a nonlinear plant's campaign runs "
            "under its own model; give one or the other",
            parameter="model",
        )
    if not (math.isfinite(spread) and 0 < spread <= 0.5):
        raise SettingsError(
            f"spread={spread!r}: the relative size of drawn changes, above 0 and at most 0.5",
            parameter="spread",
        )
    _check_noise(s.noise, model if model is not None else _model_of(s.plant))
    if not (math.isfinite(s.null_share) and 0 <= s.null_share <= 1):
        raise SettingsError(
            f"null_share={s.null_share}: a share from 0 to 1", parameter="null_share"
        )


def _model_of(plant: str | None) -> ProcessModel:
    return mill() if plant is None else plant_model(plant)


def _check_noise(noise: dict[str, float] | None, model: ProcessModel) -> None:
    for cv, sigma in (noise or {}).items():
        if cv not in model.output_names:
            raise SettingsError(
                f"noise {cv}={sigma}: {cv!r} is not a CV of {model.name} "
                f"({', '.join(model.output_names)})",
                parameter="noise",
            )
        if not (math.isfinite(sigma) and sigma >= 0):
            raise SettingsError(
                f"noise {cv}={sigma}: σ must be finite and >= 0", parameter="noise"
            )
