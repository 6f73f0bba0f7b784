"""The practical tolerances a verdict is judged against (`Tolerances`), per channel where
the bands come from the controller (`ChannelBands`, `mpmkit.relevance`); re-exported by
`mpmkit.verdicts`."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from scipy.special import ndtri

__all__ = ["ChannelBands", "Tolerances", "normal_quantile"]


def normal_quantile(confidence: float) -> float:
    """The two-sided normal quantile of a confidence level.

    Parameters
    ----------
    confidence : float
        Two-sided confidence level in (0, 1).

    Returns
    -------
    float
        z with P(|N(0, 1)| ≤ z) = ``confidence``.

    Examples
    --------
    >>> round(normal_quantile(0.95), 4)
    1.96
    """
    return float(ndtri(0.5 + confidence / 2))


@dataclass(frozen=True)
class Tolerances:
    """Practical tolerances of the verdicts.

    Parameters
    ----------
    gain : float
        Relative tolerance on the static-gain (integrator-gain) ratio: 0.05 is ±5 %.
    time_constant : float
        Relative tolerance on the time-constant ratio τ_p/τ_m.
    delay_samples : float
        Tolerance on θ_p − θ_m, in samples.
    pole : float
        A model channel whose pole lies below ``pole`` × the lowest frequency the record
        resolves is integrating for the purposes of the verdicts.
    horizon_samples : int or None
        For integrating channels the plant pole α_p is ``none`` when its effect on the step
        response over this many samples (the MPC's prediction horizon, paper eq. 1:
        N_P = 20) stays within the gain tolerance: 1 − (1 − e^{−α T})/(α T) ≤ ``gain``.
        None (default): the MPC's own horizon when the record names its tuning, else 20.
    confidence : float
        Two-sided confidence level of every interval, and of the ``none`` test.
    direction_confidence : float
        Level of the interval a direction (``higher``, ``slower``, ``longer``, …) must
        clear. Higher than ``confidence``: a wrong direction sends an engineer to
        re-identify the wrong sub-model, an ``inconclusive`` only asks for more data.
        0.998 is a 5 % family-wise error over the 27 parameters of a 3 × 3 diagnosis
        (Bonferroni).
    max_relative_error : float
        A gain or time-constant ratio whose relative standard error is above this is too
        weakly excited for its linearised interval to be trusted: that parameter alone is
        ``inconclusive``.
    gain_band, time_constant_band, delay_band : (float, float), optional
        Asymmetric bands (lower edge, upper edge) that replace the symmetric tolerances:
        gain and time-constant ratios, delay difference in samples.
    pole_band : float, optional
        The largest plant pole (1/time unit) of an integrating channel that is ``none``;
        replaces `pole_limit`'s rule.
    bands : tuple of (output, input, ChannelBands)
        Per-channel bands (the control-relevant ones, `mpmkit.relevance`); `for_channel`
        picks a channel's.
    name : str
        What the tolerances are: ``strict`` (the paper's ±5 % / ±0.3 sample) or
        ``control`` (bands from the controller's performance loss).

    Examples
    --------
    >>> tol = Tolerances(gain=0.1)
    >>> tol.gain, round(tol.z, 3)
    (0.1, 1.96)
    """

    gain: float = 0.05
    time_constant: float = 0.05
    delay_samples: float = 0.3
    pole: float = 0.1
    horizon_samples: int | None = None
    confidence: float = 0.95
    direction_confidence: float = 0.998
    max_relative_error: float = 0.2
    gain_band: tuple[float, float] | None = None
    time_constant_band: tuple[float, float] | None = None
    delay_band: tuple[float, float] | None = None
    pole_band: float | None = None
    bands: tuple = ()
    name: str = "strict"

    def __post_init__(self) -> None:
        from mpmkit.errors import SettingsError
        from mpmkit.limits import MAX_CONFIDENCE

        for name in ("gain", "time_constant", "delay_samples", "pole", "max_relative_error"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise SettingsError(
                    f"tolerance {name}={v!r} must be a finite number > 0", parameter=name
                )
        if not (0.5 <= self.confidence <= MAX_CONFIDENCE):
            raise SettingsError(
                f"confidence={self.confidence!r} must be in [0.5, {MAX_CONFIDENCE}]",
                parameter="confidence",
            )
        if not (self.confidence <= self.direction_confidence <= MAX_CONFIDENCE):
            raise SettingsError(
                f"direction_confidence={self.direction_confidence!r} must be in "
                f"[confidence, {MAX_CONFIDENCE}]",
                parameter="direction_confidence",
            )
        h = self.horizon_samples
        if h is not None and not (isinstance(h, int) and h >= 1):
            raise SettingsError(
                f"horizon_samples={self.horizon_samples!r} must be an integer >= 1",
                parameter="horizon_samples",
            )

    @property
    def z(self) -> float:
        """Two-sided normal quantile of the confidence level."""
        return normal_quantile(self.confidence)

    @property
    def z_direction(self) -> float:
        """Two-sided normal quantile of the direction confidence level."""
        return normal_quantile(self.direction_confidence)

    @property
    def gain_edges(self) -> tuple[float, float]:
        """The gain ratio's band: ``gain_band``, else 1 ± ``gain``."""
        return self.gain_band or (1.0 - self.gain, 1.0 + self.gain)

    @property
    def time_constant_edges(self) -> tuple[float, float]:
        """The time-constant ratio's band: ``time_constant_band``, else 1 ± ``time_constant``."""
        return self.time_constant_band or (1.0 - self.time_constant, 1.0 + self.time_constant)

    def delay_edges(self, ts: float) -> tuple[float, float]:
        """The delay difference's band in time units: ``delay_band`` × ts, else
        ± ``delay_samples`` × ts."""
        lo, hi = self.delay_band or (-self.delay_samples, self.delay_samples)
        return (lo * ts, hi * ts)

    def for_channel(self, output: str, input: str) -> Tolerances:
        """The tolerances of one channel: its entry of ``bands`` as the band fields.

        Examples
        --------
        >>> band = ChannelBands((0.8, 1.5), (0.5, 2.0), (-1.0, 2.0), 0.01)
        >>> tol = Tolerances(bands=(("y", "u", band),), name="control")
        >>> tol.for_channel("y", "u").gain_edges, tol.for_channel("y", "v").gain_edges
        ((0.8, 1.5), (0.95, 1.05))
        """
        for out, inp, b in self.bands:
            if (out, inp) == (output, input):
                return replace(
                    self,
                    gain_band=b.gain,
                    time_constant_band=b.time_constant,
                    delay_band=b.delay_samples,
                    pole_band=b.pole,
                    bands=(),
                )
        return self


@dataclass(frozen=True)
class ChannelBands:
    """One channel's asymmetric bands: gain ratio, time-constant ratio, delay difference
    (samples), each (lower edge, upper edge), and the largest ``none`` plant pole of an
    integrating channel (1/time unit).

    Examples
    --------
    >>> ChannelBands((0.8, 1.5), (0.5, 2.0), (-1.0, 2.0), 0.01).delay_samples
    (-1.0, 2.0)
    """

    gain: tuple[float, float]
    time_constant: tuple[float, float] | None
    delay_samples: tuple[float, float]
    pole: float | None = None


# Their public home is `mpmkit.verdicts` (what the documentation and reprs name).
for _obj in (ChannelBands, Tolerances, normal_quantile):
    _obj.__module__ = "mpmkit.verdicts"
del _obj
