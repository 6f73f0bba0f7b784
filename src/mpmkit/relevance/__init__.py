"""What a mismatch costs the controller: control-relevant tolerances, impact, ranking.

- `OperatingProfile`: the set-point changes and disturbances the loop is meant to handle;
- `LinearController`: the model's MPC with no constraint active as a linear controller,
  its cost on a profile and its stability on any plant;
- `control_tolerances`: per channel and parameter, the deviation at which the MPC's cost
  rises by the chosen performance loss or the loop loses stability (`ToleranceTable`);
- `control_impact`: what a diagnosis's fitted mismatches cost, each alone and together,
  with intervals, the relevance words ``matters`` / ``harmless`` / ``inconclusive`` and the
  ranking of the sub-models to re-identify first (`Impact`).
"""

from mpmkit._lazy import attach as _attach

__getattr__, __dir__, __all__ = _attach(
    __name__,
    {
        "._profile": ("DEFAULT_HOLD_HORIZONS", "DEFAULT_SETPOINT_SHARE", "Disturbance",
                      "OperatingProfile"),
        "._loop": ("LinearController", "frequency_grid"),
        "._channels": ("PARTS", "changed", "replace_element"),
        "._tolerances": ("ChannelTolerance", "Edge"),
        "._table": ("DEFAULT_PERFORMANCE_LOSS", "ToleranceTable", "control_tolerances"),
        "._answer": ("IMPACT_GRID", "ControlAnswer", "control_answer", "impact_of",
                     "tolerance_summary"),
        "._impact": ("ChannelImpact", "Impact", "control_impact", "relevance_verdict"),
    },
)  # fmt: skip
