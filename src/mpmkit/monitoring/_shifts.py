"""The screen's delay profile: each channel's columns at whole-sample shifts of its delay.

The screen is linearised at the model: a delay change within about a sample of the model's
reads as Δθ, a longer one does not. On the mill a PSE/CFF delay 8 samples longer read as
+1.2 to +1.85 ± 0.38 samples with the gain at 0.34–0.59, and leaked onto the matched
PSE/SFW, while the full diagnosis of the same data gave 8.00 [7.75, 8.17] samples.

A whole-sample shift s of channel ij's delay is exact and costs no filtering: it is the
channel's columns (φ, ψ, χ) s samples later. So each row keeps, beside its own normal
equations, the cross-products of every shifted column with the row's columns. A window
then fits the row once per channel and shift, with that channel's columns replaced by the
shifted ones and ỹ by ỹ − (φ_ij(θ + s) − φ_ij(θ)) (the model's response moved by the
shift), and keeps the shift whose residual sum falls most below the model's, if it falls by
more than the alarm's χ²₁ quantile: the fitted delay is then s + Δθ with Δθ the linearised
step from the shifted delay, and the row's other estimates are those of that fit.
"""

from __future__ import annotations

import math

import numpy as np

from mpmkit.models import Element
from mpmkit.monitoring._streams import _TAU_STEP, _Stream

#: Whole-sample shifts of a channel's delay that the screen tries, later and (down to no
#: delay) earlier.
SHIFTS = (1, 2, 3, 4, 6, 8, 12, 16)


def _advanced(e: Element, samples: int, ts: float) -> Element:
    """The element with its delay ``samples`` whole samples shorter (at least zero)."""
    return e.mismatched(dtheta=-min(samples * ts, e.theta)) if samples else e


class ShiftBank:
    """One row's columns at every shift: fed the MV deviations in chunks, as `_Row` is.

    ``channels`` holds per channel the MV index and its elements in the row's column
    order (φ: the model's, then the time-constant and delay sensitivities' elements) and
    ``kinds`` what they are; ``layout`` gives per (channel, shift) its columns of `push`.
    """

    def __init__(self, channels: list[tuple[int, list[Element], list[str]]], ts: float) -> None:
        self.ts = ts
        self.channels = channels
        self.advance, self.shifts, self.layout = [], [], []
        at = 0
        for c, (_, elements, _) in enumerate(channels):
            a = min(max(SHIFTS), math.floor(min(e.theta for e in elements) / ts + 1e-9))
            self.advance.append(a)
            mine = [-s for s in reversed(SHIFTS) if s <= a] + list(SHIFTS)
            self.shifts.append(mine)
            g = len(elements)
            for s in mine:
                self.layout.append((c, s, slice(at, at + g)))
                at += g
        self.width = at
        self.restart()

    def restart(self) -> None:
        """From rest (a gap in the record)."""
        self.streams = [
            [_Stream(_advanced(e, a, self.ts), self.ts) for e in elements]
            for (_, elements, _), a in zip(self.channels, self.advance, strict=True)
        ]
        self.history = [
            np.zeros((a + max(SHIFTS), len(el))) for (_, el, _), a in
            zip(self.channels, self.advance, strict=True)
        ]  # fmt: skip

    def push(self, du: np.ndarray) -> np.ndarray:
        """The shifted columns of the chunk ``du`` (n × MVs), in `layout` order."""
        n = du.shape[0]
        out = np.empty((n, self.width))
        c_at = 0
        for c, (j, _, kinds) in enumerate(self.channels):
            raw = [st.push(du[:, j]) for st in self.streams[c]]
            cols = [raw[0]] + [
                (x - raw[0]) / _TAU_STEP if kind == "tau" else x - raw[0]
                for x, kind in zip(raw[1:], kinds[1:], strict=True)
            ]
            full = np.vstack([self.history[c], np.column_stack(cols)])
            lag_max = self.history[c].shape[0]
            for s in self.shifts[c]:
                lag = self.advance[c] + s
                g = len(cols)
                out[:, c_at : c_at + g] = full[lag_max - lag : lag_max - lag + n]
                c_at += g
            self.history[c] = full[-lag_max:] if lag_max else full[:0]
        return out


def piece_sums(z: np.ndarray, nz: int, bank: ShiftBank) -> tuple:
    """Of a chunk [Z, W] (Z the row's nz columns, W the bank's): Z'Z, Z'1, samples, W'Z and
    every (channel, shift) group's own W'W, flattened in `layout` order."""
    Z, W = z[:, :nz], z[:, nz:]
    ww = [(W[:, sl].T @ W[:, sl]).ravel() for _, _, sl in bank.layout]
    return Z.T @ Z, Z.sum(axis=0), Z.shape[0], W.T @ Z, np.concatenate(ww or [np.zeros(0)])


def _segment_sums(blocks) -> dict:
    """Per segment, the sums of its pieces over the blocks."""
    out: dict = {}
    for pieces in blocks:
        for seg, *sums in pieces:
            if seg in out:
                out[seg] = [a + b for a, b in zip(out[seg], sums, strict=True)]
            else:
                out[seg] = list(sums)
    return out


def _group(bank: ShiftBank, k: int) -> tuple[int, int, slice, slice]:
    """Channel, shift, columns of W and slice of the flattened W'W of group ``k``."""
    c, s, sl = bank.layout[k]
    at = sum((x[2].stop - x[2].start) ** 2 for x in bank.layout[:k])
    g = sl.stop - sl.start
    return c, s, sl, slice(at, at + g * g)


def _transform(nz: int, g: int, params: list[int]) -> np.ndarray:
    """T with [X', 1, ỹ'] = [Z, W_k] T: the channel's columns ``params`` (its gain column
    first) replaced by W_k, ỹ' = ỹ − W_k[φ] + φ."""
    T = np.zeros((nz + g, nz))
    for i in range(nz):
        if i not in params:
            T[i, i] = 1.0
    for pos, i in enumerate(params):
        T[nz + pos, i] = 1.0
    y = nz - 1
    T[nz, y] -= 1.0
    T[params[0], y] += 1.0
    return T


def _channel_systems(segs: dict, bank: ShiftBank, c: int, nz: int, params: list[int]):
    """Every shift of channel ``c`` at once: the groups' indices, the stacked centred Z'Z
    of [X', ỹ'] (`_transform`, the constant dropped) and their raw diagonals (before
    centring: what `_solve` screens still columns against)."""
    ks = [k for k, (cc, _, _) in enumerate(bank.layout) if cc == c]
    first, g = bank.layout[ks[0]][2].start, len(params)
    at = _group(bank, ks[0])[3].start
    K = len(ks)
    M = np.zeros((K, nz + g, nz + g))
    raw = np.zeros((K, nz + g))
    for ztz, zsum, n, wtz, ww in segs.values():
        w = wtz[first : first + K * g].reshape(K, g, nz)
        m = np.empty_like(M)
        m[:, :nz, :nz], m[:, nz:, :nz] = ztz, w
        m[:, :nz, nz:] = w.transpose(0, 2, 1)
        m[:, nz:, nz:] = ww[at : at + K * g * g].reshape(K, g, g)
        raw += np.einsum("kii->ki", m)
        if n:
            v = np.concatenate([np.broadcast_to(zsum, (K, nz)), w[:, :, nz - 2]], axis=1)
            m -= v[:, :, None] * v[:, None, :] / n
        M += m
    T = _transform(nz, g, params)
    keep = [i for i in range(nz) if i != nz - 2]
    S = np.einsum("ji,kjl,lm->kim", T, M, T)[:, keep][:, :, keep]
    raw_s = np.einsum("ij,ki,ij->kj", T, raw, T)[:, keep]  # diag(T' diag(raw) T): a screen
    return ks, S, raw_s


def _ssr(S: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """Residual sums of the stacked systems ``S`` over the columns ``moving`` (NaN where
    one is singular)."""
    p = S.shape[1] - 1
    idx = np.flatnonzero(moving)
    A = S[:, idx][:, :, idx]
    rhs = S[:, idx, p]
    scale = np.sqrt(np.abs(np.einsum("kii->ki", A)))
    scale[scale == 0] = 1.0
    As = A / (scale[:, :, None] * scale[:, None, :])
    try:
        b = np.linalg.solve(As, (rhs / scale)[:, :, None])[:, :, 0] / scale
    except np.linalg.LinAlgError:
        return np.full(S.shape[0], np.nan)
    return S[:, p, p] - np.einsum("ki,ki->k", b, rhs)


def best_shift(
    bank: ShiftBank, blocks, nz: int, params_of, base: dict, q: float, solve, only: set[int]
):
    """The (channel, shift, group, fit) whose residual sum lies most below the model's
    (``base``, the unshifted fit of the window's ``blocks``) by more than ``q`` × its σ²;
    None when no shift does. Only the channels ``only`` are shifted. ``params_of(c)``:
    channel c's columns of X, gain first; ``solve``: `mpmkit.monitoring._rows._solve`
    (the chosen shift's fit, with its standard deviations and the checks of a single
    fit)."""
    if not bank.layout or not math.isfinite(base.get("ssr", math.nan)):
        return None
    segs = _segment_sums(blocks)
    moving = np.isfinite(base["b"])
    if not segs or not moving.any():
        return None
    limit = base["ssr"] - q * base["sigma"] ** 2
    n, n_seg = sum(v[2] for v in segs.values()), len(segs)
    found = []
    for c in sorted(only):
        ks, S, raw_s = _channel_systems(segs, bank, c, nz, params_of(c))
        ssr = _ssr(S, moving)
        ok = np.flatnonzero(np.isfinite(ssr) & (ssr < limit))
        found += [(float(ssr[i]), ks[i], S[i], raw_s[i]) for i in ok]
    for _, k, S, raw_s in sorted(found, key=lambda x: x[:2]):  # the best whose fit stands
        c, s, _ = bank.layout[k]
        est = solve(S, nz - 2, n, n_seg, raw_s)
        if math.isfinite(est.get("ssr", math.nan)) and est["ssr"] < limit:
            return c, s, k, est
    return None


def change_pieces(blocks_r, bank: ShiftBank, nz: int, gain_col: int, k: int) -> list:
    """The row's block pieces with the column d = φ(θ + s) − φ(θ) of group ``k`` appended
    (index ``nz``): what splits the blocks at a delay change of that shift."""
    _, _, sl, wsl = _group(bank, k)
    g = sl.stop - sl.start
    out = []
    for pieces in blocks_r:
        new = []
        for seg, ztz, zsum, n, wtz, ww in pieces:
            zd = wtz[sl.start] - ztz[gain_col]
            dd = ww[wsl].reshape(g, g)[0, 0] - 2 * wtz[sl.start, gain_col]
            dd += ztz[gain_col, gain_col]
            m = np.empty((nz + 1, nz + 1))
            m[:nz, :nz], m[nz, :nz], m[:nz, nz], m[nz, nz] = ztz, zd, zd, dd
            new.append((seg, m, np.r_[zsum, wtz[sl.start, nz - 2] - zsum[gain_col]], n))
        out.append(new)
    return out
