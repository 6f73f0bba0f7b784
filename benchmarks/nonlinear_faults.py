"""False alarms and fault verdicts on the nonlinear mill, against the re-linearised truth.

    .venv/bin/python benchmarks/nonlinear_faults.py [--seeds 10] [--hours 24]
        [--excitation prbs|dither] [--scenario none harder-ore liner-wear]

Per physical scenario: the re-linearised truth (once), then ``--seeds`` closed-loop runs of
``--hours`` with realistic noise (PSE = JT = 0.0005, SLEV = 0.05), each diagnosed by the
time-domain PMR. Prints per seed the channels said ``yes`` with their parameter words, and
per scenario the share of channels ``yes``, the verdicts right / wrong / inconclusive
against the truth, and which row checks withheld verdicts.
"""

from __future__ import annotations

import argparse
import collections
import time
import warnings

from mpmkit.detection import estimate_pmr, score_verdicts
from mpmkit.identification import linearised_truth
from mpmkit.models import mill_2013
from mpmkit.plants import load_physical
from mpmkit.simulation import simulate

NOISE = {"PSE": 0.0005, "JT": 0.0005, "SLEV": 0.05}
PARTS = ("gain", "dynamics", "delay")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--excitation", choices=("prbs", "dither"), default="prbs")
    ap.add_argument("--scenario", nargs="+", default=["none", "harder-ore", "liner-wear"])
    a = ap.parse_args()
    model = mill_2013()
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
            rec = simulate(model, physical, a.excitation, duration=a.hours, seed=seed,
                           noise=NOISE, plant="nonlinear-mill")  # fmt: skip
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
            print(f"  seed {seed}: right {right} wrong {wrong} inconclusive {undecided}; "
                  f"yes: {'; '.join(flags) or 'none'}")  # fmt: skip
        print(
            f"  {name}: {yes}/{total} channels yes ({100 * yes / total:.1f} %); verdicts "
            f"right {score['right']}, wrong {score['wrong']}, inconclusive "
            f"{score['inconclusive']}; rows withheld (channel-runs) {dict(withheld)}; "
            f"{time.perf_counter() - wall:.0f} s"
        )


if __name__ == "__main__":
    main()
