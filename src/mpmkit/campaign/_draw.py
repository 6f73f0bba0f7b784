"""Random mismatch scenarios from the Craig & MacLeod uncertainty description (SPEC §3).

Paper eq. 18 gives the relative standard deviation of each mill parameter fitted to real
data (`mpmkit.models.UNCERTAINTY`, kept with the mill case study): k of rows PSE and JT,
τ of PSE/CFF, PSE/SFW, JT/CFF, JT/SFW, θ of PSE/CFF. A drawn case changes one to three of
those channels; each uncertain parameter of a chosen channel moves by ±(0.5 … 1.5)·σ with a
random sign (τ through the pole: α × 1/(1 + δ)). A share of the cases is null (plant =
model) so false alarms can be counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpmkit.models import UNCERTAINTY
from mpmkit.simulation import ChannelMismatch, Scenario

__all__ = ["UNCERTAINTY", "CaseSpec", "draw_case", "truth_of"]


@dataclass(frozen=True)
class CaseSpec:
    """One case of a campaign: everything needed to rerun it anywhere."""

    case: int
    seed: int
    hours: float
    noise: tuple[tuple[str, float], ...]
    scenario: Scenario

    @property
    def null(self) -> bool:
        return not self.scenario.channels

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
) -> CaseSpec:
    """Draw case number ``case`` of the campaign seeded ``seed`` (independent of the others)."""
    ss = np.random.SeedSequence([seed, case])
    rng = np.random.default_rng(ss)
    run_seed = int(ss.generate_state(1)[0])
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
    )


def truth_of(spec: CaseSpec, model) -> dict[tuple[str, str], dict[str, str | None]]:
    """What the data of this case can show per channel (`Scenario.visible_truth`)."""
    return spec.scenario.visible_truth(model)
