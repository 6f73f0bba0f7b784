"""The monitor's regression per CV row: the model's responses and sensitivities fed in
chunks, the AR noise filter, and the solve of a window's summed normal equations."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from mpmkit.detection import Tolerances
from mpmkit.models import Element, ProcessModel

#: Relative step of the time-constant sensitivity (finite difference).
_TAU_STEP = 1e-4


#: Step of the delay sensitivity, share of a sample.
_DELAY_STEP = 1e-2


class _Stream:
    """One discrete element's response to one input, fed in chunks (`Element.discretize`
    and `DiscreteElement.filter` carried across chunk boundaries)."""

    def __init__(self, element: Element, ts: float) -> None:
        self.parts = [_Part(de) for de in element.discretize(ts).parts]

    def push(self, u: np.ndarray) -> np.ndarray:
        return sum(p.push(u) for p in self.parts)


class _Part:
    """One first-order part of a `_Stream` (a `SumElement` has several)."""

    def __init__(self, de) -> None:
        self.b, self.a = np.array([de.b0, de.b1]), np.array([1.0, -de.a])
        self.zi = np.zeros(1)
        self.tail = np.zeros(de.d + 1)

    def push(self, u: np.ndarray) -> np.ndarray:
        x, self.zi = signal.lfilter(self.b, self.a, u, zi=self.zi)
        full = np.concatenate([self.tail, x])
        self.tail = full[u.size :]
        return full[: u.size]


class _Fir:
    """An FIR filter (the AR polynomial A(q)) fed in chunks."""

    def __init__(self, taps: np.ndarray, width: int) -> None:
        self.taps = taps
        self.zi = np.zeros((taps.size - 1, width)) if taps.size > 1 else None

    def push(self, x: np.ndarray) -> np.ndarray:
        if self.zi is None:
            return x
        out, self.zi = signal.lfilter(self.taps, [1.0], x, axis=0, zi=self.zi)
        return out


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
        self.fir: _Fir | None = None
        self.skip = 0  # samples of the filter's start still to drop
        self.ar = np.array([1.0])
        self.sigma_ref = math.nan

    def restart(self) -> None:
        """After a gap: the responses start again from rest, the noise filter too."""
        self.streams = [(j, kind, _Stream(e, self.ts)) for j, kind, e in self.specs]
        if self.fir is not None:
            self.restart_filter()

    def restart_filter(self) -> None:
        self.fir = _Fir(self.ar, self.n_par + 1)
        self.skip = self.ar.size - 1

    def regress(self, du: np.ndarray, dy: np.ndarray) -> np.ndarray:
        """[X, 1, ỹ] of a chunk of MV and CV deviations (unfiltered)."""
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
        return np.column_stack([*cols, np.ones(dy.size), dy - phi_sum])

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


def _raw(pieces) -> np.ndarray:
    """A block's Z'Z over all its segments."""
    return sum(x[1] for x in pieces)


def _centred(blocks) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Z'Z of [X, ỹ] over the blocks with one constant per segment taken out (the constant
    column dropped), the raw diagonal (before centring), the samples and the segments:
    Σ Z'Z − Σ_segments (Z'1)(1'Z)/n."""
    S, sums, counts = None, {}, {}
    for pieces in blocks:
        for seg, ztz, zsum, n in pieces:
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
    return {"b": b, "sd": sd, "sigma": math.sqrt(sigma2), "n": n}
