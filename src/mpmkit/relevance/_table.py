"""The control-relevant tolerance table of a model and tuning, computed once and cached.

`control_tolerances` runs `mpmkit.relevance._tolerances.channel_edges` on every channel
and keeps the table in memory and on disk (JSON under ``$MPMKIT_CACHE_DIR``, else
``$XDG_CACHE_HOME/mpmkit``, else ``~/.cache/mpmkit``), keyed by a hash of the model, the
tuning, the profile, the threshold and `CACHE_VERSION`. A cache that cannot be written is
skipped silently: it only saves time.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

from mpmkit.control import MPC, MPCTuning
from mpmkit.errors import SettingsError
from mpmkit.models import ProcessModel, model_to_dict
from mpmkit.relevance._channels import PARTS, integrating_channels
from mpmkit.relevance._loop import LinearController
from mpmkit.relevance._profile import OperatingProfile
from mpmkit.relevance._tolerances import ChannelTolerance, Edge, channel_edges
from mpmkit.verdicts import ChannelBands, Tolerances

__all__ = ["DEFAULT_PERFORMANCE_LOSS", "ToleranceTable", "control_tolerances"]

#: The default performance loss that matters: +10 % of the MPC's own cost.
DEFAULT_PERFORMANCE_LOSS = 0.10

#: Bumped whenever the search or the cost changes what a table holds.
CACHE_VERSION = 4

_MEMORY: dict[str, ToleranceTable] = {}


@dataclass(frozen=True)
class ToleranceTable:
    """Per channel the control-relevant bands of gain, dynamics and delay.

    Attributes
    ----------
    model : str
        The model's name.
    performance_loss : float
        The cost rise an edge stands for (0.1: +10 %).
    nominal_cost : float
        The MPC's cost per sample on the profile with the model as the plant.
    profile : dict
        The operating profile (`OperatingProfile.to_dict`).
    channels : tuple of ChannelTolerance

    Examples
    --------
    >>> from mpmkit.control import MPCTuning
    >>> from mpmkit.models import wood_berry
    >>> table = control_tolerances(wood_berry(), MPCTuning(horizon=40), cache=False)
    >>> lo, hi = table.channel("XB", "S").band("gain")
    >>> 0.7 < lo < 1.0 < hi < 1.5, table.performance_loss
    (True, 0.1)
    """

    model: str
    performance_loss: float
    nominal_cost: float
    profile: dict
    channels: tuple[ChannelTolerance, ...]

    def channel(self, output: str, input: str) -> ChannelTolerance:
        for c in self.channels:
            if (c.output, c.input) == (output, input):
                return c
        raise KeyError((output, input))

    def tolerances(self, base: Tolerances | None = None) -> Tolerances:
        """``base`` (default `Tolerances()`) with this table's bands per channel."""
        bands = tuple((c.output, c.input, _bands(c)) for c in self.channels)
        return replace(base or Tolerances(), bands=bands, name="control")

    def to_dict(self) -> dict:
        return {
            "model": self.model,
            "performance_loss": self.performance_loss,
            "nominal_cost": self.nominal_cost,
            "profile": self.profile,
            "channels": [c.to_dict() for c in self.channels],
        }

    @classmethod
    def from_dict(cls, d: dict) -> ToleranceTable:
        def one(e):
            return Edge(e["value"], e["kind"], e.get("efold_samples", math.nan))

        def edges(e):
            return (one(e["low"]), one(e["high"]))

        chans = tuple(
            ChannelTolerance(
                c["output"], c["input"], c["integrating"], **{p: edges(c[p]) for p in PARTS}
            )
            for c in d["channels"]
        )
        return cls(d["model"], d["performance_loss"], d["nominal_cost"], d["profile"], chans)


def _bands(c: ChannelTolerance) -> ChannelBands:
    """The verdicts' bands of a channel. A delay edge at the physical floor (no delay below
    zero) is open: nothing lies beyond it."""
    lo, hi = c.delay
    delay = (-math.inf if lo.kind == "limit" else lo.value, hi.value)
    if c.integrating:
        return ChannelBands(c.band("gain"), None, delay, c.dynamics[1].value)
    return ChannelBands(c.band("gain"), c.band("dynamics"), delay, None)


def _cache_dir() -> Path:
    env = os.environ.get("MPMKIT_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mpmkit"


def _key(model: ProcessModel, tuning: MPCTuning, profile: OperatingProfile, loss: float) -> str:
    text = json.dumps(
        [CACHE_VERSION, model_to_dict(model), tuning.to_dict(), profile.to_dict(), loss],
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def control_tolerances(
    model: ProcessModel,
    tuning: MPCTuning | None = None,
    profile: OperatingProfile | None = None,
    performance_loss: float = DEFAULT_PERFORMANCE_LOSS,
    cache: bool = True,
) -> ToleranceTable:
    """The control-relevant tolerance table of ``model`` under its MPC ``tuning``.

    Parameters
    ----------
    model : ProcessModel
    tuning : MPCTuning, optional
        The MPC's settings (default `MPCTuning()`).
    profile : OperatingProfile, optional
        Set-point changes and disturbances (default: `OperatingProfile` defaults).
    performance_loss : float
        The rise of the MPC's cost that an edge stands for (0.1: +10 %).
    cache : bool
        Read and write the table cache.

    Returns
    -------
    ToleranceTable

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> table = control_tolerances(wood_berry(), MPCTuning(horizon=40), cache=False)
    >>> c = table.channel("XB", "S")
    >>> c.gain[1].kind, round(c.gain[1].value, 2)
    ('loss', 1.21)
    """
    if not (isinstance(performance_loss, int | float) and 0 < performance_loss < 100):
        raise SettingsError(
            f"performance_loss={performance_loss!r} must be a share > 0 (0.1 is +10 %)"
        )
    tuning = tuning or MPCTuning()
    profile = (profile or OperatingProfile()).resolve(model, tuning.horizon)
    key = _key(model, tuning, profile, performance_loss)  # before `within_limits`: cheap
    if cache and key in _MEMORY:
        return _MEMORY[key]
    path = _cache_dir() / f"tolerances-{key}.json"
    if cache and path.is_file():
        try:
            table = ToleranceTable.from_dict(json.loads(path.read_text()))
            _MEMORY[key] = table
            return table
        except (OSError, ValueError, KeyError, TypeError):
            pass
    table = _compute(model, tuning, profile, performance_loss)
    if cache:
        _MEMORY[key] = table
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(table.to_dict()))
        except OSError:
            pass
    return table


def _compute(model, tuning, profile, loss) -> ToleranceTable:
    lc = LinearController.of(MPC(model, tuning))
    profile = profile.within_limits(lc)
    shaping = profile.shaping(model, lc.w)
    P0 = lc.plant_response(model.G)
    J0 = float(lc.cost(P0, *shaping))
    if not (J0 > 0 and lc.stable(model.G)):
        raise SettingsError(
            f"model {model.name}: its MPC does not give a stable loop with a cost on the "
            f"profile even with the model as the plant (cost {J0:.3g}); check the tuning"
        )
    integ = integrating_channels(model)
    chans = tuple(channel_edges(lc, P0, shaping, J0, ij, ig, loss) for ij, ig in integ.items())
    return ToleranceTable(model.name, loss, J0, profile.to_dict(), chans)
