"""Sizes and magnitudes mpmkit accepts: the one table every boundary check reads.

Each limit is far beyond any real plant and well inside what the machine can hold, so a
typo (a delay of 1e6, a horizon of 100000, a year of 1-ms samples) is an error naming
the value and the allowed range instead of a crash, a hang or an exhausted memory.
"""

from __future__ import annotations

__all__ = [
    "FAR_FROM_OP",
    "MAGNITUDE",
    "MAX_CONFIDENCE",
    "MAX_CONTROL_HORIZON",
    "MAX_DELAY_SAMPLES",
    "MAX_HORIZON",
    "MAX_NAME",
    "MAX_SAMPLES",
    "MAX_SEED",
    "STILL",
    "count_text",
    "moves",
    "never_moves",
]

#: Largest dead time of one element, in samples (10 h of 10-s samples is 3,600).
MAX_DELAY_SAMPLES = 10_000
#: Longest name of a model or scenario (it appears in every message and file).
MAX_NAME = 200
#: Largest MPC prediction horizon N_P, samples.
MAX_HORIZON = 2_000
#: Largest MPC control horizon N_C, samples (the QP has N_C × n_MV variables).
MAX_CONTROL_HORIZON = 200
#: Longest simulation, samples (a year of 3-second samples is 10.5 M).
MAX_SAMPLES = 20_000_000
#: Largest seed (numpy's SeedSequence takes any non-negative integer; 2^63 − 1 is plenty).
MAX_SEED = 2**63 - 1
#: Model numbers (k, α, θ, gains) must lie within [1/MAGNITUDE, MAGNITUDE] in magnitude.
MAGNITUDE = 1e100
#: Highest confidence level of an interval (beyond, the normal quantile overflows).
MAX_CONFIDENCE = 0.999999
#: Share of a variable's range from its operating point beyond which data sit "far" from
#: it: the data checks warn of such a column, and the diagnosis withholds the gains of a
#: variable that is also at a factor of its operating point (another unit).
FAR_FROM_OP = 0.4
#: A signal whose standard deviation is at most this share of its variable's range never
#: moves (`never_moves`): round-off, not excitation.
STILL = 1e-9


def count_text(x: float) -> str:
    """A count for a message: ``1,000,000`` up to a billion, ``1.1e+298`` beyond (a tiny
    sample time makes a delay of 10^298 samples; its 300 digits are no help).

    Returns
    -------
    str
        The count with thousands separators, or in 3 significant digits when huge.

    Examples
    --------
    >>> count_text(1e6), count_text(1.1e298)
    ('1,000,000', '1.1e+298')
    """
    return f"{x:,.0f}" if abs(x) < 1e9 else f"{x:.3g}"


def never_moves(x, span, axis: int | None = None):
    """Whether ``x`` never moves: its standard deviation (along ``axis``) is at most
    `STILL` × ``span`` (its variable's range).

    Returns
    -------
    bool or numpy.ndarray
        ``np.std(x, axis=axis) <= STILL * span``.

    Examples
    --------
    >>> import numpy as np
    >>> bool(never_moves(np.full(5, 3.0), 10.0)), bool(never_moves(np.arange(5.0), 10.0))
    (True, False)
    """
    import numpy as np

    return np.std(x, axis=axis) <= STILL * span


def moves(x, span, axis: int | None = None):
    """Whether ``x`` moves: its standard deviation (along ``axis``) exceeds `STILL` ×
    ``span`` (not `never_moves`, but false for a NaN standard deviation too).

    Returns
    -------
    bool or numpy.ndarray
        ``np.std(x, axis=axis) > STILL * span``.

    Examples
    --------
    >>> import numpy as np
    >>> bool(moves(np.arange(5.0), 10.0)), bool(moves(np.array([1.0, np.nan]), 10.0))
    (True, False)
    """
    import numpy as np

    return np.std(x, axis=axis) > STILL * span
