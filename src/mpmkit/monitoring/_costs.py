"""What a monitor's alarm costs the controller: the confirmed channel's fitted mismatch
alone, on the operating profile, under the MPC's tuning (`mpmkit.relevance.impact_of`)."""

from __future__ import annotations

from dataclasses import replace

from mpmkit.control import MPC, MPCTuning
from mpmkit.errors import MpmkitError
from mpmkit.models import ProcessModel
from mpmkit.monitoring._alarms import Alarm
from mpmkit.monitoring._window import MonitorSettings
from mpmkit.verdicts import MATTERS

__all__ = ["AlarmCosts"]


class AlarmCosts:
    """Costs alarms from the fits of the full diagnosis that confirmed them; the MPC as a
    linear controller is built once, at the first alarm.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> AlarmCosts(wood_berry(), MonitorSettings()).loss
    0.1
    """

    def __init__(self, model: ProcessModel, settings: MonitorSettings) -> None:
        from mpmkit.relevance import DEFAULT_PERFORMANCE_LOSS

        self.model, self.settings = model, settings
        loss = settings.performance_loss
        self.loss = DEFAULT_PERFORMANCE_LOSS if loss is None else float(loss)
        self._controller = None
        self._tuning: MPCTuning | None = None

    def settle(self, alarms: list[Alarm], pmr, tuning: MPCTuning | None):
        """The alarms to raise, costed where the settings say (`cost`), and the texts of
        the confirmed changes not raised (``alarm_on="matters"``: each one whose cost is
        not ``matters``). Those stay known changes: they are not confirmed again.

        Returns
        -------
        (list of Alarm, list of str)
        """
        if not alarms or not self.settings.costs:
            return alarms, []
        alarms = self.cost(alarms, pmr, tuning)
        if self.settings.alarm_on != "matters":
            return alarms, []
        keep = [a for a in alarms if a.control["verdict"] == MATTERS]
        return keep, [a.text() for a in alarms if a.control["verdict"] != MATTERS]

    def cost(self, alarms: list[Alarm], pmr, tuning: MPCTuning | None) -> list[Alarm]:
        """``alarms`` with each one's ``control``: what its channel's mismatch alone costs
        (`mpmkit.relevance.ChannelImpact.to_dict`, the ``performance_loss``, and
        ``tuning``: ``given`` or ``defaults``), from ``pmr``'s fits
        (`mpmkit.detection.PMRResult`); ``inconclusive`` with a reason when it cannot be
        costed.

        Returns
        -------
        list of Alarm
        """
        from mpmkit.relevance import IMPACT_GRID, LinearController, frequency_grid, impact_of

        use = tuning or MPCTuning()
        base = {"performance_loss": self.loss, "tuning": "defaults" if tuning is None else "given"}
        try:
            if self._controller is None or self._tuning != use:
                grid = frequency_grid(IMPACT_GRID)
                self._controller = LinearController.of(MPC(self.model, use), grid)
                self._tuning = use
            impact, _ = impact_of(pmr.fits, pmr.rows, self.model, use, self.loss,
                                  self.settings.profile, self._controller)  # fmt: skip
        except MpmkitError as exc:
            cost = {"verdict": "inconclusive", "reason": f"not costed: {exc}"} | base
            return [replace(a, control=cost) for a in alarms]
        return [
            replace(a, control=impact.channel(a.output, a.input).to_dict() | base) for a in alarms
        ]
