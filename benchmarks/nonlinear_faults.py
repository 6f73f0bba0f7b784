"""False alarms and fault verdicts on the nonlinear mill, against the re-linearised truth.

    .venv/bin/python benchmarks/nonlinear_faults.py [--seeds 10] [--hours 24]
        [--excitation prbs|dither] [--scenario none harder-ore liner-wear]
        [--amplitude 1] [--noise-scale 1] [--model FILE]

Per physical scenario: the re-linearised truth (once), then ``--seeds`` closed-loop runs of
``--hours`` with realistic noise (PSE = JT = 0.0005, SLEV = 0.05), each diagnosed by the
time-domain PMR. Prints per seed the channels said ``yes`` with their parameter words, and
per scenario the share of channels ``yes``, the verdicts right / wrong / inconclusive
against the truth, and which row checks withheld verdicts. ``--amplitude`` scales the
excitation (the model's dither σ) and ``--noise-scale`` the noise (0: none): the fitted
JT/CFF ratios printed per seed then tell nonlinearity over the amplitude (they move with
it) from the first-order form's misfit (they do not).
"""

from __future__ import annotations

import argparse
import collections
import time
import warnings

from mpmkit.detection import estimate_pmr, score_verdicts
from mpmkit.identification import linearised_truth
from mpmkit.models import load_model, mill_2013
from mpmkit.plants import load_physical
from mpmkit.simulation import Excitation, simulate

NOISE = {"PSE": 0.0005, "JT": 0.0005, "SLEV": 0.05}
PARTS = ("gain", "dynamics", "delay")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--excitation", choices=("prbs", "dither"), default="prbs")
    ap.add_argument("--scenario", nargs="+", default=["none", "harder-ore", "liner-wear"])
    ap.add_argument("--amplitude", type=float, default=1.0)
    ap.add_argument("--noise-scale", type=float, default=1.0)
    ap.add_argument(
        "--model", default=None, help="the MPC's model file (default: the built-in mill-2013)"
    )
    a = ap.parse_args()
    model = mill_2013() if a.model is None else load_model(a.model).tuned_model()
    sigma = {k: a.amplitude * v for k, v in model.experiment.dither.items()}
    excitation = Excitation(a.excitation, sigma=sigma)
    noise = {k: a.noise_scale * v for k, v in NOISE.items()} if a.noise_scale > 0 else None
    warnings.simplefilter("ignore")
    for name in a.scenario:
        physical = load_physical(name)
        truth = linearised_truth(physical, model)
        beyond = [f"{o}/{i}" for (o, i), t in truth.channels.items() if t["mismatch"] == "yes"]
        print(f"== {name}: {physical.description}; truth beyond tolerance: {len(beyond)}/9")
        yes = total = 0
        score = collections.Counter()
        withheld = collections.Counter()
        wall = time.perf_counter()
        for seed in range(a.seeds):
            rec = simulate(model, physical, excitation, duration=a.hours, seed=seed,
                           noise=noise, plant="nonlinear-mill")  # fmt: skip
            chans = estimate_pmr(rec).channels()
            right, wrong, undecided = score_verdicts(chans, truth.words())
            score.update(right=right, wrong=wrong, inconclusive=undecided)
            flags = []
            for c in chans:
                total += 1
                if c["mismatch"] == "yes":
                    yes += 1
                    words = ",".join(c[p]["verdict"] for p in PARTS)
                    t = truth.channels[(c["output"], c["input"])]
                    tw = ",".join(str(t[p]) for p in PARTS)
                    flags.append(f"{c['output']}/{c['input']} {words} (truth {tw})")
                if c.get("reason"):
                    withheld[c["output"]] += 1
            jc = next(c for c in chans if (c["output"], c["input"]) == ("JT", "CFF"))
            print(f"  seed {seed}: right {right} wrong {wrong} inconclusive {undecided}; "
                  f"JT/CFF K {jc['gain']['ratio']:.3f} τ "
                  f"{jc['dynamics'].get('time_constant_ratio') or float('nan'):.3f}; "
                  f"yes: {'; '.join(flags) or 'none'}")  # fmt: skip
        print(
            f"  {name}: {yes}/{total} channels yes ({100 * yes / total:.1f} %); verdicts "
            f"right {score['right']}, wrong {score['wrong']}, inconclusive "
            f"{score['inconclusive']}; rows withheld (channel-runs) {dict(withheld)}; "
            f"{time.perf_counter() - wall:.0f} s"
        )


if __name__ == "__main__":
    main()
