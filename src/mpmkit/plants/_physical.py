"""Physical scenarios: what changes in the mill itself (ore, feed size, liners), and when.

A mismatch on the nonlinear plant is never written as a channel's gain: it is a change of
the circuit's physics, and its effect on each channel follows from the equations (the
re-linearised truth, `mpmkit.plants.linearised_truth`). A scenario file::

    name = "harder-ore"
    description = "ore 15 % harder from the start"

    [[change]]
    parameter = "hardness"   # hardness (φ_f), rock_fraction (α_r) or power_factor (liners)
    factor = 1.15            # the new value is factor × the nominal one
    start = "0h"             # when the change begins (default 0; a number is in hours)
    ramp = "0h"              # over how long it reaches its new value (0: a step)

Several changes may act together; each is held at its final value after its ramp.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from mpmkit.errors import ScenarioError, SettingsError
from mpmkit.models import TomlSource, load_builtin_or_file, parse_duration
from mpmkit.plants._layout import PARAMETER_NAMES
from mpmkit.plants._mill2013 import Mill2013

__all__ = [
    "BUILTIN_PHYSICAL",
    "PHYSICAL_PARAMETERS",
    "PhysicalChange",
    "PhysicalScenario",
    "load_physical",
]

#: The parameters a scenario may change, with what they mean.
PHYSICAL_PARAMETERS = {
    "hardness": "ore hardness φ_f, kWh per tonne of fines produced",
    "rock_fraction": "rock fraction of the feed α_r (coarser feed: more rocks)",
    "power_factor": "share of the mill power that breaks ore (liner wear lowers it)",
    "fines_fraction": "fines fraction of the feed α_f",
}
_CHANGE_KEYS = ("parameter", "factor", "start", "ramp")
_TOP_KEYS = ("name", "description", "change")


def _hours(value: object, key: str, where: str) -> float:
    if isinstance(value, int | float) and not isinstance(value, bool) and value == 0:
        return 0.0
    try:
        return parse_duration(value, "h", key)  # type: ignore[arg-type]
    except SettingsError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class PhysicalChange:
    """``parameter`` becomes ``factor`` × nominal, from ``start`` over ``ramp`` hours.

    Examples
    --------
    >>> PhysicalChange("hardness", 1.15, ramp=48.0)
    PhysicalChange(parameter='hardness', factor=1.15, start=0.0, ramp=48.0)
    """

    parameter: str
    factor: float
    start: float = 0.0
    ramp: float = 0.0

    def __post_init__(self) -> None:
        if self.parameter not in PHYSICAL_PARAMETERS:
            raise ScenarioError(
                f"physical change of {self.parameter!r}: not one of "
                f"{', '.join(PHYSICAL_PARAMETERS)}"
            )
        f = self.factor
        if isinstance(f, bool) or not isinstance(f, int | float) or not math.isfinite(f) or f <= 0:
            raise ScenarioError(f"{self.parameter}: factor={f!r} must be a number > 0")
        for key in ("start", "ramp"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0):
                raise ScenarioError(f"{self.parameter}: {key}={v!r} h must be >= 0")

    def share(self, t: np.ndarray) -> np.ndarray:
        """How far the change has gone at times ``t`` (h): 0 before, 1 after the ramp."""
        if self.ramp == 0:
            return (t >= self.start).astype(float)
        return np.clip((t - self.start) / self.ramp, 0.0, 1.0)


@dataclass(frozen=True)
class PhysicalScenario:
    """Changes of the circuit's physics; none: the plant is the nominal circuit.

    Examples
    --------
    >>> drift = PhysicalScenario("drift", (PhysicalChange("hardness", 1.15, ramp=48.0),))
    >>> round(drift.final().params.hardness, 2)
    34.04
    """

    name: str
    changes: tuple[PhysicalChange, ...] = ()
    description: str = ""
    circuit: Mill2013 = field(default_factory=Mill2013, compare=False)

    def parameters(self, t: np.ndarray) -> np.ndarray | None:
        """The circuit's parameter vectors (n, n_params) at times ``t`` (h), or None when
        nothing changes."""
        if not self.changes:
            return None
        P = np.tile(self.circuit.vector, (t.size, 1))
        for c in self.changes:
            k = PARAMETER_NAMES.index(c.parameter)
            P[:, k] *= 1.0 + (c.factor - 1.0) * c.share(t)
        return P

    def final(self) -> Mill2013:
        """The circuit once every change has run its course."""
        p = self.circuit.params
        return self.circuit.with_params(
            **{c.parameter: getattr(p, c.parameter) * c.factor for c in self.changes}
        )

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "description": self.description,
            "changes": [asdict(c) for c in self.changes],
        }


def _scenario(name: str, description: str, *changes: PhysicalChange) -> PhysicalScenario:
    return PhysicalScenario(name, tuple(changes), description)


#: Built-in physical scenarios.
BUILTIN_PHYSICAL = {
    "none": _scenario("none", "the nominal circuit: no physical change"),
    "harder-ore": _scenario(
        "harder-ore", "ore 15 % harder (φ_f × 1.15) from the start",
        PhysicalChange("hardness", 1.15),
    ),
    "liner-wear": _scenario(
        "liner-wear", "worn liners: 10 % less power breaks ore, from the start",
        PhysicalChange("power_factor", 0.90),
    ),
    "coarser-feed": _scenario(
        "coarser-feed", "10 % more rocks in the feed (α_r × 1.10), from the start",
        PhysicalChange("rock_fraction", 1.10),
    ),
    "hardness-drift": _scenario(
        "hardness-drift", "ore hardening by 15 % over 48 h from the start",
        PhysicalChange("hardness", 1.15, 0.0, 48.0),
    ),
}  # fmt: skip


def load_physical(spec: str | PhysicalScenario) -> PhysicalScenario:
    """A built-in physical scenario by name (`BUILTIN_PHYSICAL`) or a TOML file (module
    docstring); errors name the file and line.

    Returns
    -------
    PhysicalScenario
        The scenario, its changes checked against `PHYSICAL_PARAMETERS`.

    Examples
    --------
    >>> load_physical("harder-ore").changes
    (PhysicalChange(parameter='hardness', factor=1.15, start=0.0, ramp=0.0),)
    """
    if isinstance(spec, PhysicalScenario):
        return spec
    src = load_builtin_or_file(spec, BUILTIN_PHYSICAL, "physical scenario", ScenarioError)
    if not isinstance(src, TomlSource):
        return src
    path, doc = src.path, src.doc
    src.check_top(_TOP_KEYS, ScenarioError)
    tables = src.tables("change", ScenarioError)
    changes = []
    for n, t in enumerate(tables):
        where = f"{path}:{src.line('change', n, 'parameter') or '?'}"
        for key in t:
            if key not in _CHANGE_KEYS:
                raise ScenarioError(
                    f"{path}:{src.line('change', n, key) or '?'}: unknown key {key!r} in "
                    f"change {n + 1} (allowed: {', '.join(_CHANGE_KEYS)})"
                )
        if "parameter" not in t or "factor" not in t:
            raise ScenarioError(f"{where}: change {n + 1} needs 'parameter' and 'factor'")
        try:
            changes.append(
                PhysicalChange(
                    str(t["parameter"]),
                    t["factor"],
                    _hours(t.get("start", 0), "start", where),
                    _hours(t.get("ramp", 0), "ramp", where),
                )
            )
        except ScenarioError as exc:
            raise ScenarioError(f"{where}: {exc}") from None
    return PhysicalScenario(
        str(doc.get("name", path.stem)), tuple(changes), str(doc.get("description", ""))
    )
