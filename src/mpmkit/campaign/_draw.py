"""Random mismatch scenarios from the Craig & MacLeod uncertainty description (SPEC §3).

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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpmkit.models import UNCERTAINTY
from mpmkit.plants import PHYSICAL_PARAMETERS, PhysicalChange, PhysicalScenario
from mpmkit.simulation import ChannelMismatch, Scenario

__all__ = ["UNCERTAINTY", "CaseSpec", "draw_case", "draw_physical", "truth_of"]

#: Size of a drawn physical change, share of the nominal value.
PHYSICAL_CHANGE = (0.05, 0.15)


@dataclass(frozen=True)
class CaseSpec:
    """One case of a campaign: everything needed to rerun it anywhere."""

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


def draw_case(
    case: int,
    seed: int,
    hours: float,
    noise: dict[str, float] | None,
    null_share: float = 0.2,
    max_channels: int = 3,
    plant: str | None = None,
    excitation: str = "dither",
) -> CaseSpec:
    """Draw case number ``case`` of the campaign seeded ``seed`` (independent of the others);
    with a ``plant``, a physical change of it (`draw_physical`)."""
    ss = np.random.SeedSequence([seed, case])
    rng = np.random.default_rng(ss)
    run_seed = int(ss.generate_state(1)[0])
    if plant is not None:
        return CaseSpec(
            case=case,
            seed=run_seed,
            hours=float(hours),
            noise=tuple(sorted((noise or {}).items())),
            scenario=Scenario("none"),
            plant=plant,
            physical=draw_physical(rng, f"case-{case}", null_share),
            excitation=excitation,
        )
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
    return CaseSpec(
        case=case,
        seed=run_seed,
        hours=float(hours),
        noise=tuple(sorted((noise or {}).items())),
        scenario=Scenario(f"case-{case}", tuple(channels)),
        excitation=excitation,
    )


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
    nonlinear plant the re-linearised truth (`mpmkit.identification.linearised_truth`)."""
    if spec.physical is not None:
        from mpmkit.identification import linearised_truth

        return linearised_truth(spec.physical, model).words()
    return spec.scenario.visible_truth(model)
