"""The monitor's regression per CV row: the model's responses and sensitivities fed in
chunks (with their shifted copies, `mpmkit.monitoring._shifts`), the AR noise filter, and
the solve of a window's summed normal equations."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpmkit.detection import (
    Tolerances,
    delay_verdict,
    gain_verdict,
    mismatch_of,
    time_constant_verdict,
)
from mpmkit.models import Element, ProcessModel
from mpmkit.monitoring._shifts import ShiftBank, piece_sums
from mpmkit.monitoring._streams import _DELAY_STEP, _TAU_STEP, _Fir, _Stream
from mpmkit.monitoring._window import _part

__all__ = ["_DELAY_STEP", "_Fir", "_Row", "_by_segment", "_centred", "_solve", "read_channel"]


@dataclass(frozen=True)
class _Param:
    """One estimated parameter of a row: its regressor column and what it is."""

    channel: int  # index into the row's channels
    kind: str  # "gain", "dynamics" or "delay"


class _Row:
    """The regressors, noise filter and block sums of one CV row."""

    def __init__(self, model: ProcessModel, i: int, w_low: float, tol: Tolerances) -> None:
        ts = model.sample_time
        self.i = i
        self.cols = [j for j in range(len(model.inputs)) if model.G[i, j] is not None]
        self.elements = [model.G[i, j] for j in self.cols]
        # the diagnosis's rule: a pole below the window's lowest frequency is an integrator
        # (its gain and time constant are one direction of the data: only k is estimable)
        self.integrating = [e.alpha < tol.pole * w_low for e in self.elements]
        self.ts = ts
        self.specs: list[tuple[int, str, Element]] = []
        self.params: list[_Param] = []
        for c, (j, e) in enumerate(zip(self.cols, self.elements, strict=True)):
            self.specs.append((j, "phi", e))
            self.params.append(_Param(c, "gain"))
            if not self.integrating[c]:
                slow = e.mismatched(1 / (1 + _TAU_STEP), e.alpha / (1 + _TAU_STEP))
                self.specs.append((j, "tau", slow))
                self.params.append(_Param(c, "dynamics"))
            later = e.mismatched(dtheta=_DELAY_STEP * ts)
            self.specs.append((j, "delay", later))
            self.params.append(_Param(c, "delay"))
        self.streams = [(j, kind, _Stream(e, ts)) for j, kind, e in self.specs]
        self.n_par = len(self.params) + 1  # and the constant
        self.nz = self.n_par + 1  # the columns [X, 1, ỹ]; the bank's follow
        self.bank = ShiftBank(
            [
                (j, [e for jj, _, e in self._of(c)], [kind for _, kind, _ in self._of(c)])
                for c, j in enumerate(self.cols)
            ],
            ts,
        )
        self.fir: _Fir | None = None
        self.skip = 0  # samples of the filter's start still to drop
        self.ar = np.array([1.0])
        self.sigma_ref = math.nan

    def _of(self, c: int) -> list[tuple[int, str, object]]:
        """The specs of channel ``c`` (φ, then its sensitivities), in column order."""
        return [s for s, p in zip(self.specs, self.params, strict=True) if p.channel == c]

    @property
    def gain_columns(self) -> list[int]:
        """Each channel's gain column of X."""
        return [self.columns_of(c)[0] for c in range(len(self.cols))]

    def columns_of(self, c: int) -> list[int]:
        """Channel ``c``'s columns of X, its gain's first."""
        return [k for k, p in enumerate(self.params) if p.channel == c]

    def restart(self) -> None:
        """After a gap: the responses start again from rest, the noise filter too."""
        self.streams = [(j, kind, _Stream(e, self.ts)) for j, kind, e in self.specs]
        self.bank.restart()
        if self.fir is not None:
            self.restart_filter()

    def restart_filter(self) -> None:
        self.fir = _Fir(self.ar, self.nz + self.bank.width)
        self.skip = self.ar.size - 1

    def sums(self, z: np.ndarray) -> tuple:
        """A filtered chunk's sums (`mpmkit.monitoring._shifts.piece_sums`)."""
        return piece_sums(z, self.nz, self.bank)

    def regress(self, du: np.ndarray, dy: np.ndarray) -> np.ndarray:
        """[X, 1, ỹ, W] of a chunk of MV and CV deviations (unfiltered), W the shifted
        columns (`ShiftBank.push`)."""
        cols, phi_sum = [], np.zeros(dy.size)
        phi = phi_sum
        for j, kind, st in self.streams:
            out = st.push(du[:, j])
            if kind == "phi":
                phi = out
                phi_sum = phi_sum + phi
                cols.append(phi)
            elif kind == "tau":
                cols.append((out - phi) / _TAU_STEP)
            else:  # per _DELAY_STEP of a sample; rescaled to time units in `_parts`
                cols.append(out - phi)
        return np.column_stack([*cols, np.ones(dy.size), dy - phi_sum, self.bank.push(du)])

    def whiten(self, z: np.ndarray) -> np.ndarray:
        """The chunk through A(q), the filter's first samples dropped."""
        out = self.fir.push(z)
        if self.skip:
            drop = min(self.skip, out.shape[0])
            self.skip -= drop
            out = out[drop:]
        return out


def _by_segment(chunks: list[tuple[int, np.ndarray]]) -> list[tuple[int, np.ndarray]]:
    """Consecutive chunks of one segment joined: [(segment, rows)] in order."""
    out: list[tuple[int, list[np.ndarray]]] = []
    for g, z in chunks:
        if out and out[-1][0] == g:
            out[-1][1].append(z)
        else:
            out.append((g, [z]))
    return [(g, np.vstack(zs)) for g, zs in out]


def _centred(blocks) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Z'Z of [X, ỹ] over the blocks with one constant per segment taken out (the constant
    column dropped), the raw diagonal (before centring), the samples and the segments:
    Σ Z'Z − Σ_segments (Z'1)(1'Z)/n."""
    S, sums, counts = None, {}, {}
    for pieces in blocks:
        for seg, ztz, zsum, n, *_ in pieces:
            S = ztz.copy() if S is None else S + ztz
            sums[seg] = sums.get(seg, 0.0) + zsum
            counts[seg] = counts.get(seg, 0) + n
    if S is None:
        return np.zeros((1, 1)), np.zeros(1), 0, 0
    raw = np.diag(S).copy()
    for seg, zsum in sums.items():
        if counts[seg]:
            S = S - np.outer(zsum, zsum) / counts[seg]
    keep = [k for k in range(S.shape[0]) if k != S.shape[0] - 2]  # all but the constant
    return S[np.ix_(keep, keep)], raw[keep], sum(counts.values()), len(sums)


#: A regressor whose variance about its segment means is below this share of its raw
#: second moment does not move (an MV held at a limit or in manual): it is left out.
_STILL = 1e-9


#: Above this condition number of the equilibrated normal equations the row is not solved.
_MAX_COND = 1e12


def _solve(S: np.ndarray, p: int, n: int, n_const: int = 0, raw=None) -> dict:
    """Least squares from Z'Z of Z = [X, ỹ] (p columns of X) over n samples, ``n_const``
    constants already taken out: the estimates b, their standard deviations
    σ √diag((X'X)⁻¹), σ and n. Columns that do not move (centred variance below `_STILL`
    × ``raw``) are left out and get NaN; so does everything when the rest is singular."""
    XtX, Xty, yty = S[:p, :p], S[:p, p], S[p, p]
    nan = np.full(p, math.nan)
    empty = {"b": nan, "sd": nan, "sigma": math.nan, "n": n}
    diag = np.diag(XtX)
    moving = diag > (_STILL * raw[:p] if raw is not None else 0.0)
    moving &= diag > 0
    idx = np.flatnonzero(moving)
    if n <= idx.size + n_const or idx.size == 0:
        return empty
    A, rhs = XtX[np.ix_(idx, idx)], Xty[idx]
    scale = np.sqrt(np.diag(A))
    Xs = A / np.outer(scale, scale)  # equilibrated: the regressors differ by decades
    if not np.isfinite(Xs).all() or np.linalg.cond(Xs) > _MAX_COND:
        return empty
    inv = np.linalg.inv(Xs)
    bk = (inv @ (rhs / scale)) / scale
    ssr = float(yty - bk @ rhs)
    if not ssr > 0:
        return empty
    sigma2 = ssr / (n - idx.size - n_const)
    d = np.diag(inv)
    sdk = np.where(d > 0, np.sqrt(np.abs(d) * sigma2), math.nan) / scale
    b, sd = nan.copy(), nan.copy()
    b[idx], sd[idx] = bk, sdk
    return {"b": b, "sd": sd, "sigma": math.sqrt(sigma2), "n": n, "ssr": ssr}


def read_channel(model: ProcessModel, row: _Row, where: tuple[int, int], est: dict, tol) -> dict:
    """Channel ``where`` = (c, j) of ``row`` (its c-th, on MV j) read from the row's fit
    ``est`` (`_solve`, and where the row was read at a shifted delay its ``shift`` and
    ``since``): per parameter the estimate, its interval at ``tol``'s level and the Table 2
    verdict; ``mismatch`` of the three."""
    c, j = where
    ts = model.sample_time
    z = tol.z
    b, sd = est["b"], est["sd"]
    shift = est.get("shift")
    off = shift[1] if shift is not None and shift[0] == c else 0
    out: dict = {"output": model.outputs[row.i].name, "input": model.inputs[j].name}
    out["integrating"] = row.integrating[c]
    for k, p in enumerate(row.params):
        if p.channel != c:
            continue
        if p.kind == "gain":
            g, s = 1.0 + b[k], sd[k]
            v = gain_verdict(g, g - z * s, g + z * s, tol) if math.isfinite(s) else "inconclusive"
            out["gain"] = _part(g, s, z, v, "ratio")
        elif p.kind == "dynamics":
            t, s = 1.0 + b[k], sd[k]
            ok = math.isfinite(s) and t - z * s > 0
            v = time_constant_verdict(t, t - z * s, t + z * s, tol) if ok else "inconclusive"
            out["dynamics"] = _part(t, s, z, v, "time_constant_ratio")
        else:
            # the column is φ(θ + δ) − φ with δ = _DELAY_STEP·ts: Δθ = b·δ
            # (from the delay shifted by ``off`` whole samples, `_shifts`)
            d, s = (b[k] * _DELAY_STEP + off) * ts, sd[k] * _DELAY_STEP * ts
            v = (
                delay_verdict(d, d - z * s, d + z * s, ts, tol)
                if math.isfinite(s)
                else "inconclusive"
            )
            out["delay"] = _part(d, s, z, v, "difference")
            out["delay"]["unit"] = model.time_unit
            out["delay"]["difference_samples"] = d / ts if math.isfinite(d) else None
            if off:
                out["delay"]["screen_shift_samples"] = off
    if "since" in est:
        out["screen_since"] = est["since"]
    words = [out["gain"]["verdict"], out["delay"]["verdict"]]
    if "dynamics" in out:
        words.append(out["dynamics"]["verdict"])
    else:  # an integrating channel: its pole is not a direction of the linearised fit
        out["dynamics"] = {"verdict": None, "note": "integrating channel: pole not watched"}
    out["mismatch"] = mismatch_of(*words)
    return out
