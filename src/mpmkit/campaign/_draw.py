"""Random mismatch scenarios from the Craig & MacLeod uncertainty description.

Paper eq. 18 gives the relative standard deviation of each mill parameter fitted to real
data (`mpmkit.models.UNCERTAINTY`, kept with the mill case study): k of rows PSE and JT,
τ of PSE/CFF, PSE/SFW, JT/CFF, JT/SFW, θ of PSE/CFF. A drawn case changes one to three of
those channels; each uncertain parameter of a chosen channel moves by ±(0.5 … 1.5)·σ with a
random sign (τ through the pole: α × 1/(1 + δ)). A share of the cases is null (plant =
model) so false alarms can be counted.

With a nonlinear plant (``plant="nonlinear-mill"``) a case is a physical change instead
(`draw_physical`): one or two of the circuit's parameters (ore hardness, rock or fines
fraction of the feed: ×(1 ± 0.05…0.15); liner wear: the power factor × (0.85…0.95)), and
its truth is the circuit re-linearised at the operating point the MPC takes it to.

With any other model (``model=``, a model file) a case is drawn the same way over that
model's own channels (`draw_generic`): no fitted uncertainty is known, so every parameter of
a chosen channel has the same relative spread (``spread``, default 20 %), and a delay moves
by whole samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpmkit.campaign._settings import GENERIC_SPREAD, CampaignSettings
from mpmkit.models import UNCERTAINTY, ProcessModel
from mpmkit.plants import PHYSICAL_PARAMETERS, PhysicalChange, PhysicalScenario
from mpmkit.simulation import ChannelMismatch, Scenario

__all__ = [
    "GENERIC_SPREAD",
    "UNCERTAINTY",
    "CaseSpec",
    "draw_case",
    "draw_generic",
    "draw_physical",
    "truth_of",
]

#: Size of a drawn physical change, share of the nominal value.
PHYSICAL_CHANGE = (0.05, 0.15)
#: Whole samples a generic model's drawn delay change moves by (either sign).
GENERIC_DELAY_SAMPLES = (1, 3)
#: A channel whose model pole is below this (per time unit) is integrating (the truth's rule).
INTEGRATING_BELOW = 1e-3


@dataclass(frozen=True)
class CaseSpec:
    """One case of a campaign: everything needed to rerun it anywhere.

    Examples
    --------
    >>> from mpmkit.campaign import CampaignSettings, plan
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> spec = plan(CampaignSettings(2, seed=1, hours=(6.0,), model=model, null_share=0.0))[1]
    >>> spec.case, spec.hours, spec.null, spec.noise_label
    (1, 6.0, False, 'none')
    >>> [(c["output"], c["input"]) for c in spec.changes()]
    [('XD', 'S'), ('XB', 'R')]
    """

    case: int
    seed: int
    hours: float
    noise: tuple[tuple[str, float], ...]
    scenario: Scenario
    #: The nonlinear plant of the case (None: the plant is the model with ``scenario``).
    plant: str | None = None
    physical: PhysicalScenario | None = None
    #: Set-point excitation of the PMR run: ``dither`` (the paper's) or ``prbs``.
    excitation: str = "dither"
    #: The model of a campaign over a model other than the mill (None: the mill, or the
    #: nonlinear plant's model), with its ``[mpc]`` as its experiments' tuning.
    model: ProcessModel | None = None

    @property
    def null(self) -> bool:
        if self.physical is not None:
            return not self.physical.changes
        return not self.scenario.channels

    def changes(self) -> list[dict]:
        """What the case changes: the scenario's channels, or the physical changes."""
        if self.physical is not None:
            return self.physical.to_dict()["changes"]
        return self.scenario.to_dict()["channels"]

    @property
    def noise_label(self) -> str:
        return ",".join(f"{k}={v:g}" for k, v in self.noise) or "none"


def draw_case(case: int, settings: CampaignSettings, max_channels: int = 3) -> CaseSpec:
    """Draw case number ``case`` of the campaign ``settings`` (independent of the others).

    With ``settings.plant``, a physical change of it (`draw_physical`); with
    ``settings.model``, a change of its channels (`draw_generic`); else a change of the
    mill's uncertain channels (paper eq. 18). Its run length is ``settings.hours_of(case)``.

    Returns
    -------
    CaseSpec
        Everything needed to run the case anywhere.

    Examples
    --------
    >>> spec = draw_case(0, CampaignSettings(1, seed=5, hours=(12.0,)))
    >>> spec.case, spec.hours, spec == draw_case(0, CampaignSettings(9, seed=5, hours=(12.0,)))
    (0, 12.0, True)
    """
    seed, hours, noise, null_share = (
        settings.seed, settings.hours_of(case), settings.noise, settings.null_share
    )  # fmt: skip
    plant, excitation, model = settings.plant, settings.excitation, settings.model
    ss = np.random.SeedSequence([seed, case])
    rng = np.random.default_rng(ss)
    run_seed = int(ss.generate_state(1)[0])

    def spec(scenario: Scenario, **extra) -> CaseSpec:
        return CaseSpec(case=case, seed=run_seed, hours=float(hours),
                        noise=tuple(sorted((noise or {}).items())), scenario=scenario,
                        excitation=excitation, **extra)  # fmt: skip

    if plant is not None:
        physical = draw_physical(rng, f"case-{case}", null_share)
        return spec(Scenario("none"), plant=plant, physical=physical)
    if model is not None:
        name = f"case-{case}"
        drawn = draw_generic(rng, model, name, settings.spread, null_share, max_channels)
        return spec(drawn, model=model)
    return spec(_draw_mill(rng, f"case-{case}", null_share, max_channels))


def _draw_mill(
    rng: np.random.Generator, name: str, null_share: float, max_channels: int
) -> Scenario:
    """A random change of one to ``max_channels`` of the mill's uncertain channels, each
    parameter by ±(0.5 … 1.5)·σ of paper eq. 18 (none with ``null_share``)."""
    channels = []
    if rng.random() >= null_share:
        keys = list(UNCERTAINTY)
        picked = rng.choice(len(keys), size=int(rng.integers(1, max_channels + 1)), replace=False)
        for k in sorted(picked):
            out, inp = keys[k]
            mult = {"gain": 1.0, "pole": 1.0, "delay": 1.0}
            for param, sigma in UNCERTAINTY[(out, inp)].items():
                delta = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.5) * sigma)
                delta = max(delta, -0.8)  # no sign flips or vanishing parameters
                if param == "gain":
                    mult["gain"] = 1.0 + delta
                elif param == "tau":
                    mult["pole"] = 1.0 / (1.0 + delta)
                else:
                    mult["delay"] = 1.0 + delta
            channels.append(ChannelMismatch(out, inp, **mult))
    return Scenario(name, tuple(channels))


def draw_generic(
    rng: np.random.Generator,
    model: ProcessModel,
    name: str,
    spread: float = GENERIC_SPREAD,
    null_share: float = 0.2,
    max_channels: int = 3,
) -> Scenario:
    """A random change of one to ``max_channels`` of ``model``'s channels (none with
    ``null_share``).

    Each of a chosen channel's gain, time constant and delay changes with probability ½
    (at least one does): the static gain and the time constant by a factor 1 ± (0.5 … 1.5)
    ``spread`` (the time constant at the same static gain, `ChannelMismatch.time_constant`;
    ``spread`` ≤ 0.5 keeps both above 0.25),
    the delay by 1 … 3 whole samples either way (never below 0; a delay under one sample
    only lengthens), so every drawn change lies beyond the diagnosis's default tolerances.
    An integrating channel's pole is left alone: no finite record shows it.
    """
    if rng.random() < null_share:
        return Scenario(name)
    cells = [(i, j) for i, j, e in model.G if e is not None]
    n = int(rng.integers(1, min(max_channels, len(cells)) + 1))
    picked = sorted(rng.choice(len(cells), size=n, replace=False))
    ts = model.sample_time
    channels = []
    for k in picked:
        i, j = cells[k]
        e = model.G[i, j]
        integrating = e.alpha < INTEGRATING_BELOW  # as `Scenario.visible_truth` reads it
        change = {"gain": False, "tau": False, "delay": False}
        while not any(change.values()):
            change = {p: bool(rng.random() < 0.5) for p in change}
        if integrating:
            change["tau"] = False
            change["gain"] = change["gain"] or not change["delay"]
        mult: dict[str, float] = {}
        for param in ("gain", "tau"):
            if change[param]:
                delta = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.5) * spread)
                mult["gain" if param == "gain" else "time_constant"] = 1.0 + delta
        if change["delay"]:
            shift = int(rng.integers(GENERIC_DELAY_SAMPLES[0], GENERIC_DELAY_SAMPLES[1] + 1))
            shift *= int(rng.choice([-1, 1]))
            theta = min(p.theta for p in e.parts)
            if theta < ts * (1 - 1e-9):  # less than a sample to take away: lengthen it
                shift = abs(shift)
            mult["delay_shift"] = max(shift * ts, -theta)
        channels.append(ChannelMismatch(model.outputs[i].name, model.inputs[j].name, **mult))
    return Scenario(name, tuple(channels))


def draw_physical(
    rng: np.random.Generator, name: str, null_share: float = 0.2, max_changes: int = 2
) -> PhysicalScenario:
    """A random physical change from the start of the run (none with ``null_share``)."""
    if rng.random() < null_share:
        return PhysicalScenario(name, (), "no physical change")
    keys = list(PHYSICAL_PARAMETERS)
    picked = rng.choice(len(keys), size=int(rng.integers(1, max_changes + 1)), replace=False)
    changes = []
    for k in sorted(picked):
        size = float(rng.uniform(*PHYSICAL_CHANGE))
        sign = -1.0 if keys[k] == "power_factor" else float(rng.choice([-1.0, 1.0]))
        changes.append(PhysicalChange(keys[k], 1.0 + sign * size))
    text = ", ".join(f"{c.parameter} × {c.factor:.3f}" for c in changes)
    return PhysicalScenario(name, tuple(changes), text)


def truth_of(spec: CaseSpec, model) -> dict[tuple[str, str], dict[str, str | None]]:
    """What the data of this case can show per channel: `Scenario.visible_truth`, or for a
    nonlinear plant the re-linearised truth (`mpmkit.identification.linearised_truth`).

    Returns
    -------
    dict
        Keyed by (output, input) name: the Table 2 words ``mismatch``, ``gain``,
        ``dynamics`` and ``delay`` of the plant against ``model``.

    Examples
    --------
    >>> from mpmkit.campaign import CampaignSettings, plan
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> spec = plan(CampaignSettings(2, seed=1, hours=(6.0,), model=model, null_share=0.0))[1]
    >>> truth_of(spec, model)[("XB", "R")]
    {'mismatch': 'yes', 'gain': 'none', 'dynamics': 'slower', 'delay': 'none'}
    """
    if spec.physical is not None:
        from mpmkit.identification import linearised_truth

        return linearised_truth(spec.physical, model).words()
    return spec.scenario.visible_truth(model)
