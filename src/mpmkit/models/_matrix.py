"""Transfer-function matrices of delayed first-order elements and their discrete realisation."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mpmkit.errors import ModelError
from mpmkit.models._element import DiscreteElement, DiscreteSum, Element

__all__ = ["StateSpace", "TransferMatrix"]


@dataclass(frozen=True)
class StateSpace:
    """Discrete realisation ``x⁺ = A x + B u``, ``y = C x`` (no feed-through).

    The state holds one delay line per input, shared by every element of that column, then
    one state per element. ``C_channel[i, j]`` picks the contribution ŷ_ij of element
    (i, j), so ``C = C_channel.sum(axis=1)``.

    Examples
    --------
    >>> from mpmkit.models import wood_berry
    >>> model = wood_berry()
    >>> ss = model.G.realize(model.sample_time)
    >>> ss.A.shape, ss.C_channel.shape
    ((14, 14), (2, 2, 14))
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    C_channel: np.ndarray
    ts: float

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def freqresp(self, omega: np.ndarray | float) -> np.ndarray:
        """``C (zI − A)^{-1} B`` at ``z = e^{jω ts}``, shape (n_out, n_in, n_omega)."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        eye = np.eye(self.n_states)
        out = np.empty((self.C.shape[0], self.B.shape[1], w.size), dtype=complex)
        for n, z in enumerate(np.exp(1j * w * self.ts)):
            out[:, :, n] = self.C @ np.linalg.solve(z * eye - self.A, self.B)
        return out

    def simulate(self, u: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """Outputs (n_samples, n_out) for inputs ``u`` (n_samples, n_in), from ``x0`` or rest."""
        u = np.asarray(u, dtype=float)
        x = np.zeros(self.n_states) if x0 is None else np.asarray(x0, dtype=float).copy()
        y = np.empty((u.shape[0], self.C.shape[0]))
        for n in range(u.shape[0]):
            y[n] = self.C @ x
            x = self.A @ x + self.B @ u[n]
        return y


class TransferMatrix:
    """An n_out × n_in matrix of `Element` (``None`` where an input does not act).

    Parameters
    ----------
    elements : sequence of sequences of Element or None
        Row i, column j is the element from input j to output i (paper eq. 2a).

    Examples
    --------
    >>> from mpmkit.models import Element
    >>> G = TransferMatrix([[Element(2.0, 0.5, 1.0), None], [None, Element(1.0, 0.0)]])
    >>> G.shape, G[1, 1].alpha
    ((2, 2), 0.0)
    """

    def __init__(self, elements: Sequence[Sequence[Element | None]]) -> None:
        rows = [list(r) for r in elements]
        if not rows or not rows[0]:
            raise ModelError("a transfer matrix needs at least one row and one column")
        n_in = len(rows[0])
        for i, r in enumerate(rows):
            if len(r) != n_in:
                raise ModelError(f"row {i} has {len(r)} elements, row 0 has {n_in}")
            for j, e in enumerate(r):
                if e is not None and not isinstance(e, Element):
                    raise ModelError(f"element ({i}, {j}) is {type(e).__name__}, not Element")
        if all(e is None for r in rows for e in r):
            raise ModelError("a transfer matrix needs at least one non-zero element")
        self._rows = tuple(tuple(r) for r in rows)

    @property
    def shape(self) -> tuple[int, int]:
        return len(self._rows), len(self._rows[0])

    def __getitem__(self, ij: tuple[int, int]) -> Element | None:
        i, j = ij
        return self._rows[i][j]

    def __iter__(self):
        for i, r in enumerate(self._rows):
            for j, e in enumerate(r):
                yield i, j, e

    def __eq__(self, other: object) -> bool:
        return isinstance(other, TransferMatrix) and self._rows == other._rows

    def __repr__(self) -> str:
        return f"TransferMatrix({[list(r) for r in self._rows]!r})"

    def map(self, fn) -> TransferMatrix:
        """A new matrix with ``fn(i, j, element)`` in place of each non-zero element."""
        return TransferMatrix(
            [
                [None if e is None else fn(i, j, e) for j, e in enumerate(r)]
                for i, r in enumerate(self._rows)
            ]
        )

    def freqresp(self, omega: np.ndarray | float) -> np.ndarray:
        """Continuous ``G(jω)``, shape (n_out, n_in, n_omega); zero where no element."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        n_out, n_in = self.shape
        out = np.zeros((n_out, n_in, w.size), dtype=complex)
        for i, j, e in self:
            if e is not None:
                out[i, j] = e.freqresp(w)
        return out

    def discretize(self, ts: float) -> list[list[DiscreteElement | DiscreteSum | None]]:
        """Per-element exact ZOH discretisations (see `Element.discretize`)."""
        return [[None if e is None else e.discretize(ts) for e in r] for r in self._rows]

    def realize(self, ts: float) -> StateSpace:
        """One discrete state-space realisation of the whole matrix.

        Input j has one delay line as long as the longest delay of its column needs; every
        element of the column reads its taps from it (no delay chain per element). Each
        element adds one state, so the order is Σ_j L_j + (number of elements).
        """
        disc = self.discretize(ts)
        n_out, n_in = self.shape
        lengths = [
            max((d.taps for d in (row[j] for row in disc) if d), default=0) for j in range(n_in)
        ]
        offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(int)
        n_delay = int(offsets[-1])
        # a sum of elements adds one state per part, all read into its channel
        elems = [
            (i, j, part)
            for i, row in enumerate(disc)
            for j, d in enumerate(row)
            if d
            for part in d.parts
        ]
        nx = n_delay + len(elems)
        A = np.zeros((nx, nx))
        B = np.zeros((nx, n_in))
        C_channel = np.zeros((n_out, n_in, nx))
        for j in range(n_in):
            if lengths[j]:
                base = offsets[j]
                B[base, j] = 1.0  # z_j[0] <- u_n
                for lag in range(1, lengths[j]):
                    A[base + lag, base + lag - 1] = 1.0  # z_j[l] <- z_j[l-1]
        for s, (i, j, d) in enumerate(elems):
            row = n_delay + s
            A[row, row] = d.a
            # u_{n-d}: the input itself when d == 0, else z_j[d-1]
            if d.d == 0:
                B[row, j] += d.b0
            else:
                A[row, offsets[j] + d.d - 1] += d.b0
            if d.b1 != 0.0:
                A[row, offsets[j] + d.d] += d.b1  # u_{n-d-1} = z_j[d]
            C_channel[i, j, row] = 1.0
        return StateSpace(A=A, B=B, C=C_channel.sum(axis=1), C_channel=C_channel, ts=float(ts))

    def channel_outputs(self, u: np.ndarray, ts: float) -> np.ndarray:
        """Per-channel outputs ŷ_ij for inputs ``u`` (n_samples, n_in), from rest.

        Returns an array (n_out, n_in, n_samples); zero where no element. Each element is
        run as the exact discrete filter ``z^{-d-1}(b0 + b1 z^{-1}) / (1 − a z^{-1})``.
        """
        u = np.asarray(u, dtype=float)
        n_out, n_in = self.shape
        if u.ndim != 2 or u.shape[1] != n_in:
            raise ModelError(f"inputs have shape {u.shape}; expected (n_samples, {n_in})")
        out = np.zeros((n_out, n_in, u.shape[0]))
        for i, row in enumerate(self.discretize(ts)):
            for j, d in enumerate(row):
                if d is not None:
                    out[i, j] = d.filter(u[:, j])
        return out
