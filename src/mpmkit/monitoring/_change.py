"""When a watched parameter changed: the block boundary that best splits a row's blocks
into a before and an after value of it (`change_time`); and the full diagnosis of the data
kept since then (`diagnose_since`)."""

from __future__ import annotations

import warnings

import numpy as np

from mpmkit.data import Record
from mpmkit.errors import MpmkitError


def diagnose_since(raw: list, model, start: float | None, n_warm: int, n_min: int, tolerances):
    """`mpmkit.detection.estimate_pmr` of the kept chunks ``raw`` ((segment, time, u, y))
    from ``n_warm`` samples before ``start`` on (those only run the model's responses
    in); None when fewer than ``n_min`` (and 50) samples follow the warm-up, or the
    diagnosis refuses the data."""
    from mpmkit.detection import PMRSettings, estimate_pmr

    if not raw:
        return None
    t = np.concatenate([c[1] for c in raw])
    u = np.vstack([c[2] for c in raw])
    y = np.vstack([c[3] for c in raw])
    g = np.concatenate([np.full(len(c[1]), c[0]) for c in raw])
    warm = n_warm * model.sample_time
    # from a warm-up before the start on: the diagnosis drops the warm-up from each
    # segment, so the record is cut there rather than told a longer warm-up
    cut = t >= (start if start is not None else t[0]) - warm
    t, u, y, g = t[cut], u[cut], y[cut], g[cut]
    if t.size == 0 or np.sum(t >= t[0] + warm) < max(n_min, 50):
        return None
    starts = tuple(int(k) for k in np.flatnonzero(np.r_[True, np.diff(g) != 0]))
    rec = Record(time=t, u=u, y=y, r=None, model=model, segments=starts)
    settings = PMRSettings(tolerances=tolerances, warmup=warm)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return estimate_pmr(rec, settings)
    except MpmkitError:
        return None


def change_time(
    blocks: list, ends: list[float], k: int, p: int, block_time: float
) -> tuple[float | None, tuple[float, float] | None]:
    """The start of the change of column ``k`` over the row's ``blocks`` (per block, its
    pieces ``(segment, Z'Z, Z'1, samples, ...)``; ``ends`` their end times, ``block_time``
    their length), ``p`` the index of ỹ in Z'Z and ``p − 1`` the constant's: least squares
    from the blocks' sums, with the boundaries within the 95 % level of χ²₁.

    Returns the estimated start and the span of starts within that level (None, None when
    fewer than two blocks).
    """
    nb = len(blocks)
    c = p - 1  # the constant's column
    segs = sorted({x[0] for pieces in blocks for x in pieces})
    per = {g: sum(x[1] for pieces in blocks for x in pieces if x[0] == g) for g in segs}
    total = sum(per.values())
    n = sum(x[3] for pieces in blocks for x in pieces)
    params = list(range(c))
    # the regression: the parameters, one constant per segment (as the window fit has),
    # and from the cut on column k and a level (an integrating channel's change from τ on
    # is (ρ − 1)(φ(t) − φ(τ)): a split slope and level)
    m = len(params) + len(segs)
    base = np.zeros((m, m))
    base[:c, :c] = total[np.ix_(params, params)]
    rhs0 = np.zeros(m)
    rhs0[:c] = total[params, p]
    for q, g in enumerate(segs):
        base[:c, c + q] = base[c + q, :c] = per[g][params, c]
        base[c + q, c + q] = per[g][c, c]
        rhs0[c + q] = per[g][c, p]
    after = {g: np.zeros_like(total) for g in segs}
    ssr = []
    for cut in range(nb - 1, 0, -1):  # the change from the start of block `cut` on
        for x in blocks[cut]:
            after[x[0]] = after[x[0]] + x[1]
        a = sum(after.values())
        A = np.zeros((m + 2, m + 2))
        A[:m, :m] = base
        cross = np.zeros((m, 2))
        cross[:c] = a[np.ix_(params, [k, c])]
        for q, g in enumerate(segs):
            cross[c + q] = after[g][c, [k, c]]
        A[:m, m:], A[m:, :m] = cross, cross.T
        A[m:, m:] = a[np.ix_([k, c], [k, c])]
        rhs = np.r_[rhs0, a[[k, c], p]]
        b = np.linalg.lstsq(A, rhs, rcond=1e-12)[0]
        ssr.append((float(total[p, p] - b @ rhs), cut))
    if not ssr:
        return None, None
    best, cut = min(ssr)
    # a residual sum is >= 0, but noise-free data leave round-off below it: the best cut
    # must stay within its own band
    sigma2 = max(best, 0.0) / max(n - m - 2, 1)
    near = [q for v, q in ssr if v - best <= 3.84 * sigma2]

    def start(q: int) -> float:
        return ends[q] - block_time

    # a boundary stands for its block: the start lies within [first, last + one block)
    return start(cut), (start(min(near)), start(max(near)) + block_time)
