"""Every rule that withholds a verdict once a channel is judged, in one declared order.

A gate takes a judged channel and the evidence about it and returns the channel, a
direction withheld where the evidence says the data do not support it. `GATES` lists
them in the order they apply; `apply_gates` is the one loop that applies them. A gate
whose evidence is absent (None or empty) passes the channel through, so one order serves
both estimators: the spectral estimate reads its delay off a phase (`delay_at_bound`),
the time-domain fit has an edge check and residual tests. The record-level gate
(`unit_gain`) comes last: its evidence compares the gains of every row.

What judging itself withholds (a ratio known to worse than ``max_relative_error``, an
estimate that could not be made) is in `mpmkit.detection._verdicts.judge`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from scipy.special import ndtri

from mpmkit.detection._verdicts import ChannelFit, hold_delay, hold_part, weak_gain, withhold
from mpmkit.models import Element
from mpmkit.verdicts import FASTER, HIGHER, INVERTED, LOWER, SLOWER, YES, Tolerances

__all__ = ["CHANNEL_GATES", "GATES", "RECORD_GATES", "Evidence", "apply_gates"]

#: A direction whose Wald distance from its tolerance edge is beyond this many times the
#: edge check's level (in cost, σ²) is not checked: the Wald picture would have to be
#: off by half in standard errors.
EDGE_SKIP = 4.0
_EDGES = {HIGHER: 1, LOWER: 0, FASTER: 0, SLOWER: 1}  # which end of the band


@dataclass(frozen=True)
class Evidence:
    """What the gates know about one judged channel besides its estimate.

    Parameters
    ----------
    element : Element
        The model's element of the channel.
    tolerances : Tolerances
        The verdicts' tolerances.
    ts : float
        Sample time.
    delay_from_phase : bool
        The delay was read off the phase of Π̂ (the spectral fit).
    edge : callable, optional
        (``"gain"`` | ``"dynamics"``, ratio) → the rise of the row's cost, in σ², with the
        ratio held there and the row refitted (`mpmkit.detection.timedomain.edge_cost`).
    delay_grid : int
        How many whole-sample delays the fit scanned for the channel (with ``edge``).
    misfit : str
        Why the row's fit does not explain its data (residual tests); empty when it does.
    noise : str
        Why the row's fit rests on its noise model; empty when it does not.
    direct : str
        Why the estimate is the direct spectral one, whose bias in closed loop the data
        cannot bound; empty otherwise.
    nonstationary : str
        Why the channel's excitation is not stationary; empty when it is.
    unit : str
        Why a variable of the channel looks recorded in another unit; empty otherwise.

    Examples
    --------
    >>> from mpmkit.models import Element
    >>> from mpmkit.verdicts import Tolerances
    >>> ev = Evidence(Element(1.0, 0.1, 0.0), Tolerances(), 1.0, misfit="residuals not white")
    >>> bool(ev.misfit), ev.edge is None
    (True, True)
    """

    element: Element
    tolerances: Tolerances
    ts: float
    delay_from_phase: bool = False
    edge: Callable[[str, float], float] | None = None
    delay_grid: int = 0
    misfit: str = ""
    noise: str = ""
    direct: str = ""
    nonstationary: str = ""
    unit: str = ""


def delay_at_bound(fit: ChannelFit, ev: Evidence) -> ChannelFit:
    """A delay read off the phase at the bound θ_p = 0: the fit set it there, not the data.

    Returns
    -------
    ChannelFit
        ``fit``, or ``fit`` with the verdicts its evidence does not support withheld.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> from mpmkit.detection._estimate import ChannelEstimate
    >>> from mpmkit.detection._verdicts import judge
    >>> from mpmkit.verdicts import Tolerances
    >>> e, tol = Element(2.0, 0.01, 30.0), Tolerances()
    >>> est = ChannelEstimate(False, 1.5, 0.01, -30.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, tol, 10.0)
    >>> fit.delay.verdict, delay_at_bound(fit, Evidence(e, tol, 10.0, True)).delay.verdict
    ('shorter', 'inconclusive')
    """
    theta = ev.element.theta
    if ev.delay_from_phase and theta > 0 and fit.dtheta <= -theta + 1e-6 * theta:
        return hold_delay(fit, "delay at the bound θ_p = 0")
    return fit


def weak_delay(fit: ChannelFit, ev: Evidence) -> ChannelFit:
    """A delay direction needs a gain ratio known within ``max_relative_error``.

    Where it is not, the delay is read off a response (or a phase) buried in noise, and
    its interval can sit on a local minimum of the cost.

    Returns
    -------
    ChannelFit
        ``fit``, or ``fit`` with the verdicts its evidence does not support withheld.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> from mpmkit.detection._estimate import ChannelEstimate
    >>> from mpmkit.detection._verdicts import judge
    >>> from mpmkit.verdicts import Tolerances
    >>> e, tol = Element(2.0, 0.01, 30.0), Tolerances()
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([0.25, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, tol, 10.0)
    >>> fit.delay.verdict, weak_delay(fit, Evidence(e, tol, 10.0)).delay.verdict
    ('longer', 'inconclusive')
    """
    if weak_gain(fit, ev.tolerances):
        return hold_delay(fit, "ratio too weakly estimated")
    return fit


def _edge_level(fit: ChannelFit, ev: Evidence) -> float:
    """The cost rise, in σ², a direction needs at its edge: z² at the direction level,
    Bonferroni over the whole-sample delays the delay interval spans, or over every delay
    the fit scanned when the gain is weak (its delay was picked from a scan)."""
    tol, ts = ev.tolerances, ev.ts
    lo_d, hi_d = fit.delay.ci
    if math.isfinite(lo_d) and math.isfinite(hi_d):  # the whole samples in the interval
        n_delays = max(1, math.floor(hi_d / ts + 1e-9) - math.ceil(lo_d / ts - 1e-9) + 1)
    else:
        n_delays = ev.delay_grid
    if weak_gain(fit, tol):
        n_delays = max(n_delays, ev.delay_grid)
    z = float(-ndtri((1 - tol.direction_confidence) / 2 / n_delays))
    return z * z


def edge_check(fit: ChannelFit, ev: Evidence) -> ChannelFit:
    """Withhold a gain or time-constant direction the data do not reject the edge of.

    Each direction is tested once more where the Wald interval may mislead: with the ratio
    held at its tolerance edge (1 ± tolerance; 0 for ``inverted``) and the row refitted
    from the model's values, the cost must rise by `_edge_level`. A weakly excited
    channel's gain can look significant by the look-elsewhere effect of its delay scan;
    this is the check that catches it.

    Returns
    -------
    ChannelFit
        ``fit``, or ``fit`` with the verdicts its evidence does not support withheld.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> from mpmkit.detection._estimate import ChannelEstimate
    >>> from mpmkit.detection._verdicts import judge
    >>> from mpmkit.verdicts import Tolerances
    >>> e, tol = Element(2.0, 0.01, 30.0), Tolerances()
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([1e-2, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, tol, 10.0)
    >>> ev = Evidence(e, tol, 10.0, edge=lambda kind, value: 0.5)  # a cost that hardly rises
    >>> fit.gain.verdict, edge_check(fit, ev).gain.verdict
    ('higher', 'inconclusive')
    """
    if ev.edge is None or fit.mismatch != YES:
        return fit
    tol = ev.tolerances
    limit = _edge_level(fit, ev)
    for part, edges in (("gain", tol.gain_edges), ("dynamics", tol.time_constant_edges)):
        v = getattr(fit, part)
        if part == "dynamics" and fit.integrating:
            continue
        if v.verdict == INVERTED:
            edge = 0.0
        elif v.verdict in _EDGES:
            edge = edges[_EDGES[v.verdict]]
        else:
            continue
        se = (v.ci[1] - v.ci[0]) / (2 * tol.z)
        if se > 0 and ((v.estimate - edge) / se) ** 2 > EDGE_SKIP * limit:
            continue
        rise = ev.edge(part, edge)
        if rise < limit:
            fit = hold_part(
                fit,
                part,
                f"held at {edge:g} and refitted from the model's values, the cost rises by "
                f"only {rise:.1f} σ² (the direction needs {limit:.1f})",
            )
    return fit


def misfit(fit: ChannelFit, ev: Evidence) -> ChannelFit:
    """Withhold every verdict of a row whose fit does not explain its data.

    Returns
    -------
    ChannelFit
        ``fit``, or ``fit`` with the verdicts its evidence does not support withheld.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> from mpmkit.detection._estimate import ChannelEstimate
    >>> from mpmkit.detection._verdicts import judge
    >>> from mpmkit.verdicts import Tolerances
    >>> e, tol = Element(2.0, 0.01, 30.0), Tolerances()
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, tol, 10.0)
    >>> misfit(fit, Evidence(e, tol, 10.0, misfit="residuals not white")).mismatch
    'inconclusive'
    """
    return withhold(fit, ev.misfit) if ev.misfit else fit


def noise_dependence(fit: ChannelFit, ev: Evidence) -> ChannelFit:
    """Withhold every verdict of a row whose fit rests on its noise model.

    Returns
    -------
    ChannelFit
        ``fit``, or ``fit`` with the verdicts its evidence does not support withheld.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> from mpmkit.detection._estimate import ChannelEstimate
    >>> from mpmkit.detection._verdicts import judge
    >>> from mpmkit.verdicts import Tolerances
    >>> e, tol = Element(2.0, 0.01, 30.0), Tolerances()
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, tol, 10.0)
    >>> noise_dependence(fit, Evidence(e, tol, 10.0, noise="noise models disagree")).mismatch
    'inconclusive'
    """
    return withhold(fit, ev.noise) if ev.noise else fit


def direct_estimate(fit: ChannelFit, ev: Evidence) -> ChannelFit:
    """Withhold every verdict of a direct spectral estimate the closed loop biases.

    Returns
    -------
    ChannelFit
        ``fit``, or ``fit`` with the verdicts its evidence does not support withheld.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> from mpmkit.detection._estimate import ChannelEstimate
    >>> from mpmkit.detection._verdicts import judge
    >>> from mpmkit.verdicts import Tolerances
    >>> e, tol = Element(2.0, 0.01, 30.0), Tolerances()
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, tol, 10.0)
    >>> direct_estimate(fit, Evidence(e, tol, 10.0, direct="direct estimate")).mismatch
    'inconclusive'
    """
    return withhold(fit, ev.direct) if ev.direct else fit


def nonstationary(fit: ChannelFit, ev: Evidence) -> ChannelFit:
    """Withhold every verdict of a channel whose excitation is not stationary.

    Returns
    -------
    ChannelFit
        ``fit``, or ``fit`` with the verdicts its evidence does not support withheld.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> from mpmkit.detection._estimate import ChannelEstimate
    >>> from mpmkit.detection._verdicts import judge
    >>> from mpmkit.verdicts import Tolerances
    >>> e, tol = Element(2.0, 0.01, 30.0), Tolerances()
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, tol, 10.0)
    >>> nonstationary(fit, Evidence(e, tol, 10.0, nonstationary="a step")).mismatch
    'inconclusive'
    """
    return withhold(fit, ev.nonstationary) if ev.nonstationary else fit


def unit_gain(fit: ChannelFit, ev: Evidence) -> ChannelFit:
    """Withhold the gain direction of a channel with a variable in another unit.

    Returns
    -------
    ChannelFit
        ``fit``, or ``fit`` with the verdicts its evidence does not support withheld.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> from mpmkit.detection._estimate import ChannelEstimate
    >>> from mpmkit.detection._verdicts import judge
    >>> from mpmkit.verdicts import Tolerances
    >>> e, tol = Element(2.0, 0.01, 30.0), Tolerances()
    >>> est = ChannelEstimate(False, 1.5, 0.01, 40.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, tol, 10.0)
    >>> held = unit_gain(fit, Evidence(e, tol, 10.0, unit="MFO in kg/s"))
    >>> held.gain.verdict, held.delay.verdict
    ('inconclusive', 'longer')
    """
    return hold_part(fit, "gain", ev.unit) if ev.unit else fit


Gate = Callable[[ChannelFit, Evidence], ChannelFit]

#: The gates of one channel, in the order they apply.
CHANNEL_GATES: tuple[Gate, ...] = (
    delay_at_bound,
    weak_delay,
    edge_check,
    misfit,
    noise_dependence,
    direct_estimate,
    nonstationary,
)
#: The gates whose evidence needs the whole record, after every channel's.
RECORD_GATES: tuple[Gate, ...] = (unit_gain,)
#: Every gate, in the one order they apply.
GATES: tuple[Gate, ...] = CHANNEL_GATES + RECORD_GATES


def apply_gates(
    fit: ChannelFit, evidence: Evidence, gates: tuple[Gate, ...] = CHANNEL_GATES
) -> ChannelFit:
    """Apply ``gates`` to a judged channel in their declared order.

    Returns
    -------
    ChannelFit
        The channel with the directions its evidence does not support withheld.

    Examples
    --------
    >>> import numpy as np
    >>> from mpmkit.models import Element
    >>> from mpmkit.detection._estimate import ChannelEstimate
    >>> from mpmkit.detection._verdicts import judge
    >>> from mpmkit.verdicts import Tolerances
    >>> e, tol = Element(2.0, 0.01, 30.0), Tolerances()
    >>> est = ChannelEstimate(False, 1.5, 0.01, 0.0, np.diag([1e-4, 1e-8, 1.0]), length=1e5)
    >>> fit = judge(e, est, tol, 10.0)
    >>> held = apply_gates(fit, Evidence(e, tol, 10.0, misfit="residuals not white"))
    >>> fit.mismatch, held.mismatch, held.reason
    ('yes', 'inconclusive', 'residuals not white')
    """
    for gate in gates:
        fit = gate(fit, evidence)
    return fit
