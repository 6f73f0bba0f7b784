"""A moving-window diagnosis of a growing record, updated block by block (`mpmkit monitor`).

Each CV row i is watched through the time-domain form of the diagnosis, linearised at the
model (one Gauss–Newton step from it, so the update is linear least squares):

    ỹ_i = y_i − ŷ_i = Σ_j [(ρ_ij − 1) φ_ij + (r_ij − 1) ψ_ij + Δθ_ij χ_ij] + c_i + H_i e_i,

with φ_ij the model element's response to the recorded MV j (its deviation from the
operating point), ψ_ij = ∂φ/∂r its sensitivity to the time constant scaled by r at the same
static gain, χ_ij = ∂φ/∂θ to the delay, and ŷ_i = y_op,i + Σ_j φ_ij the model's prediction.
So ρ is the static-gain ratio K_p/K_m (integrator-gain ratio of an integrating channel,
which has no ψ), r the time-constant ratio τ_p/τ_m and Δθ = θ_p − θ_m, the quantities of
paper Table 2. The gain enters exactly (φ is linear in it); the time constant and delay to
first order. That is the screen: cheap, and what decides when to look closer. An alarm is
raised only when the full diagnosis (`mpmkit.detection.estimate_pmr`) of the data since
the change's estimated start confirms a direction (`mpmkit.monitoring._alarms`). Each
segment of the record (between gaps) has its own constant c_i, taken out by centring the
block sums per segment.

The noise model H_i = 1/A_i(q) is the AR polynomial (order by BIC) of the reference window's
residuals: the first full window, taken as the time the model was known to match. Every
series is filtered by A_i(q) once, as it arrives; the normal equations of each block of
``every`` are summed once and a window is the sum of its blocks, so an update costs one
block of filtering and a solve, whatever the window's length (the running normal equations
of the direct method of closed-loop identification).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy import signal

from mpmkit._json import finite as _finite
from mpmkit.control import MPCTuning
from mpmkit.data import Record
from mpmkit.detection import (
    Tolerances,
    ar_fit,
    mismatch_of,
)
from mpmkit.errors import DataError
from mpmkit.models import ProcessModel, convert_time
from mpmkit.monitoring._alarms import DIRECTIONS, Alarm, AlarmRule, false_alarm_share
from mpmkit.monitoring._change import change_time, diagnose_since
from mpmkit.monitoring._costs import AlarmCosts
from mpmkit.monitoring._rows import (
    _DELAY_STEP,
    _by_segment,
    _centred,
    _Fir,
    _Row,
    _solve,
    read_channel,
)
from mpmkit.monitoring._shifts import best_shift, change_pieces
from mpmkit.monitoring._window import (
    MonitorSettings,
    WindowResult,
    _compact,
    _estimate_key,
    _settled,
)

__all__ = ["Monitor", "MonitorSettings", "WindowResult"]

#: Highest order of the reference window's AR noise model.
_MAX_AR = 10

#: The keys of a full diagnosis's estimate of each parameter, in the order looked for.
_ESTIMATES = {"gain": ("ratio",), "dynamics": ("time_constant_ratio", "plant_pole"),
              "delay": ("difference",)}  # fmt: skip


class Monitor:
    """The moving-window diagnosis of one model's record, fed as the record grows.

    Parameters
    ----------
    model : ProcessModel
        The controller's model.
    settings : MonitorSettings, optional
        Window, update interval, tolerances, alarm persistence, what alarms cost.
    tuning : MPCTuning, optional
        The MPC the alarms are costed under (default: `run`'s record's, else defaults).

    `feed` takes the next rows of the record (MVs and CVs in engineering units) and
    returns the windows completed by them; `results` holds every window so far.

    Examples
    --------
    A gain change on XD/R at 600 min, raised after three updates of 200-min windows:

    >>> from mpmkit.models import wood_berry
    >>> from mpmkit.simulation import ChannelMismatch, Scenario, simulate
    >>> model = wood_berry()
    >>> later = Scenario("later", (ChannelMismatch("XD", "R", gain=2.0, start=600),))
    >>> rec = simulate(model, later, duration=2000, seed=2, noise={"XD": 0.01, "XB": 0.005})
    >>> monitor = Monitor(model, MonitorSettings(window=200, every=50, warmup=0))
    >>> len(monitor.run(rec)), monitor.reference
    (37, (0.0, 200.0))
    >>> [(a.output, a.input, a.parameter, a.direction, a.start)
    ...  for a in monitor.alarms if a.kind == "model"]
    [('XD', 'R', 'gain', 'higher', 600.0)]
    """

    def __init__(
        self,
        model: ProcessModel,
        settings: MonitorSettings | None = None,
        tuning: MPCTuning | None = None,
    ) -> None:
        self.model = model
        self.settings = settings or MonitorSettings()
        self.tuning = tuning  # the alarms' costs' MPC (None: a record's in `run`, else defaults)
        self._costs = AlarmCosts(model, self.settings)
        self._pmr = None  # the last full diagnosis (`_confirm`): the fits an alarm costs
        self._looks: dict[str, float] = {}  # per row, the end of its alarms' last refresh
        #: per active alarm's key, its latest reading: (estimate, ci, at) (`_refresh`)
        self._latest: dict[tuple[str, str, str], tuple] = {}
        self.n_window, self.n_every, self.n_warm = self.settings.samples(model)
        w_low = 2 * math.pi / (self.n_window * model.sample_time)
        tol = self.settings.tolerances
        self.rows = [_Row(model, i, w_low, tol) for i in range(len(model.outputs))]
        #: per row and channel, the bank's group of the delay shift its last reading is
        #: nearest (a whole sample or more away), and whether the row was read at it
        self._split: list[dict[int, tuple[int, bool]]] = [{} for _ in self.rows]
        self.n_seen = 0  # samples fed
        self._skip_until = self.n_warm  # samples before this feed the responses only
        self._next_time = 0.0
        self._ref_blocks = 0
        self._marks: list[float] = []  # time at the end of each block
        self._segment = 0  # a gap starts a new one: each has its own constant
        #: the last window and its warm-up as fed: (segment, time, u, y) chunks
        self._raw: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        self._raw_n = 0
        self._ref_raw: list[list[tuple[int, np.ndarray]]] = [[] for _ in self.rows]
        self._block_rows: list[list[tuple[int, np.ndarray]]] = [[] for _ in self.rows]
        self._block_fill = 0
        #: per block, per row, per segment in it: (segment, Z'Z, Z'1, samples)
        self.blocks: list[list[list[tuple[int, np.ndarray, np.ndarray, int]]]] = []
        self.block_ends: list[float] = []
        self.results: list[WindowResult] = []
        self.updates = 0
        #: every update's implied false-alarm rate, and its window end and ratios
        #: (`_compact`): what the summary and the timeline need (`FIELDS`)
        self.rates: list[float] = []
        self.series: list[np.ndarray] = []
        self.alarms: list[Alarm] = []
        self.reference: tuple[float, float] | None = None
        self._ts = model.sample_time
        st = self.settings
        self._alarm_tol = replace(tol, direction_confidence=st.alarm_confidence)
        self._rule = AlarmRule(st.persist, st.noise_ratio)
        self._where = {
            (model.outputs[row.i].name, model.inputs[row.cols[p.channel]].name, p.kind): (r, k)
            for r, row in enumerate(self.rows)
            for k, p in enumerate(row.params)
        }

    # feeding ---------------------------------------------------------------------------

    def feed(
        self, u: np.ndarray, y: np.ndarray, time: np.ndarray | None = None
    ) -> list[WindowResult]:
        """Take the next samples (n × MVs, n × CVs, engineering units; ``time`` in the
        model's time unit, default on from the last sample) and return the windows they
        complete. Samples are taken as consecutive: call `gap` between two that are not."""
        m = self.model
        u = np.asarray(u, dtype=float)
        y = np.asarray(y, dtype=float)
        if u.ndim != 2 or u.shape[1] != len(m.inputs) or y.shape != (u.shape[0], len(m.outputs)):
            raise DataError(
                f"monitor: expected {len(m.inputs)} MV and {len(m.outputs)} CV columns of the "
                f"same length, got {u.shape} and {y.shape}"
            )
        if not (np.isfinite(u).all() and np.isfinite(y).all()):
            raise DataError("monitor: the data hold NaN or infinite values")
        n = u.shape[0]
        ts = self._ts
        t = self._next_time + np.arange(n) * ts if time is None else np.asarray(time, float)
        if n:
            self._next_time = float(t[-1]) + ts
        du, dy = u - m.u_op, y - m.y_op
        done: list[WindowResult] = []
        start = 0
        while start < n:
            # cut at the end of a warm-up and at each block's end
            if self.n_seen < self._skip_until:
                stop = self._skip_until - self.n_seen
            else:
                stop = self.n_every - self._block_fill
            stop = min(start + stop, n)
            self._keep(t[start:stop], u[start:stop], y[start:stop])
            self._take(du[start:stop], dy[start:stop], t[start:stop], done)
            start = stop
        return done

    def _keep(self, t: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
        """Hold the raw samples of the last window and its warm-up (for `_confirm`)."""
        self._raw.append((self._segment, t.copy(), u.copy(), y.copy()))
        self._raw_n += t.size
        limit = self.n_window + self.n_warm
        while self._raw and self._raw_n - self._raw[0][1].size >= limit:
            self._raw_n -= self._raw.pop(0)[1].size

    def gap(self) -> None:
        """The next sample does not follow the last one: the responses restart from rest
        and a warm-up is left out again (blocks and windows go on)."""
        for row in self.rows:
            row.restart()
        self._skip_until = self.n_seen + self.n_warm
        self._segment += 1

    def _take(self, du: np.ndarray, dy: np.ndarray, t: np.ndarray, done: list) -> None:
        n = du.shape[0]
        zs = [row.regress(du, dy[:, row.i]) for row in self.rows]
        k0 = self.n_seen
        self.n_seen += n
        if k0 < self._skip_until:
            return  # the responses run, nothing is summed
        self._block_fill += n
        for r, z in enumerate(zs):
            if self.reference is None:
                self._ref_raw[r].append((self._segment, z))
            else:
                self._block_rows[r].append((self._segment, self.rows[r].whiten(z)))
        if self._block_fill < self.n_every:
            return
        self._block_fill = 0
        self._marks.append(float(t[-1]) + self._ts)
        if self.reference is not None:
            self._close_blocks(1, done)
            return
        self._ref_blocks += 1
        if self._ref_blocks == self.n_window // self.n_every:
            self._set_reference()
            for r, row in enumerate(self.rows):
                # each segment through the noise filter from its own start (the last
                # segment's filter goes on with the data that follow)
                self._block_rows[r] = []
                for g, z in _by_segment(self._ref_raw[r]):
                    row.restart_filter()
                    self._block_rows[r].append((g, row.whiten(z)))
                self._ref_raw[r] = []
            self._close_blocks(self._ref_blocks, done)

    def _close_blocks(self, count: int, done: list) -> None:
        """Turn the filtered samples gathered into ``count`` blocks of `n_every`."""
        per_row = []
        for r, chunks in enumerate(self._block_rows):
            width = self.rows[r].nz + self.rows[r].bank.width
            z = np.vstack([c for _, c in chunks]) if chunks else np.zeros((0, width))
            g = np.concatenate([np.full(len(c), s) for s, c in chunks]) if chunks else np.zeros(0)
            per_row.append((z, g))
        self._block_rows = [[] for _ in self.rows]
        for b in range(count):
            sums = []
            for row, (z, g) in zip(self.rows, per_row, strict=True):
                n_z = z.shape[0]
                # the filter's dropped start is taken from the first block
                lo = max(0, n_z - (count - b) * self.n_every)
                hi = max(0, n_z - (count - b - 1) * self.n_every)
                pieces = []
                for seg in np.unique(g[lo:hi]):
                    part = z[lo:hi][g[lo:hi] == seg]
                    pieces.append((int(seg), *row.sums(part)))
                sums.append(pieces)
            self.blocks.append(sums)
            self.block_ends.append(self._marks[len(self._marks) - count + b])
        # four windows of blocks are kept: the change-time search reaches back that far
        keep = 4 * (self.n_window // self.n_every)
        del self.blocks[:-keep], self.block_ends[:-keep]
        k = self.n_window // self.n_every
        if len(self.blocks) >= k:
            res = self._window(len(self.blocks) - k, len(self.blocks))
            series = _compact(res, self._ts)  # the screen's, before `_judge` settles words
            res.alarms = self._judge(res)
            self.alarms += res.alarms
            raised = {(a.output, a.input, a.parameter) for a in self.alarms if a.kind == "model"}
            res.active = sum(self._rule.active(key) for key in raised)
            done.append(res)
            self.results.append(res)
            self.updates += 1
            self.rates.append(res.false_alarms_per_30_days)
            self.series.append(_settled(series, res, self._ts))
            if self.settings.history is not None:
                del self.results[: -self.settings.history]
            del self._marks[:-keep]

    # the reference window ----------------------------------------------------------------

    def _set_reference(self) -> None:
        for r, row in enumerate(self.rows):
            parts = _by_segment(self._ref_raw[r])
            z = np.vstack([c for _, c in parts])
            g = np.concatenate([np.full(len(c), k) for k, (_, c) in enumerate(parts)])
            # the regressors with one constant per segment (the constant column replaced)
            nz = row.nz
            X = np.column_stack([z[:, : nz - 2], g[:, None] == np.arange(len(parts))])
            b, *_ = np.linalg.lstsq(X, z[:, nz - 1], rcond=None)
            e = z[:, nz - 1] - X @ b
            pieces = [e[g == k] for k in range(len(parts))]
            row.ar = ar_fit(pieces, 0, _MAX_AR)
            ew = np.concatenate(
                [signal.lfilter(row.ar, [1.0], x)[row.ar.size - 1 :] for x in pieces]
            )
            row.fir = _Fir(row.ar, z.shape[1])
            row.skip = row.ar.size - 1
            row.sigma_ref = float(np.sqrt(np.mean(ew**2)))
        k = self.n_window // self.n_every
        self.reference = (self._marks[-k] - self.n_every * self._ts, self._marks[-1])

    # one window -------------------------------------------------------------------------

    def _window(self, b0: int, b1: int) -> WindowResult:
        m, tol = self.model, self.settings.tolerances
        ts = self._ts
        channels, rows = [], []
        for r, row in enumerate(self.rows):
            est, fit = self._screen(r, b0, b1)
            out = m.outputs[row.i].name
            rows.append(
                {
                    "output": out,
                    "sigma": _finite(est["sigma"]),
                    "sigma_reference": _finite(row.sigma_ref),
                    "sigma_ratio": _finite(est["sigma"] / row.sigma_ref)
                    if row.sigma_ref > 0
                    else None,
                    "noise_model": f"AR({row.ar.size - 1})",
                    "n_samples": est["n"],
                }
            )
            for c, j in enumerate(row.cols):
                channels.append(self._channel(row, c, j, fit, tol, ts))
        start = self.block_ends[b0] - self.n_every * ts
        return WindowResult(start, self.block_ends[b1 - 1], channels, rows)

    def _screen(self, r: int, b0: int, b1: int) -> tuple[dict, dict]:
        """Row ``r``'s fit of blocks [b0, b1) at the model, and the fit its channels read:
        the window's, or its last quarter's where only that one shows a direction at the
        alarm level (a change the window straddles: seen four times sooner at twice the
        σ); each at a channel's shifted delay where one fits better (`best_shift`)."""
        row, q = self.rows[r], self._alarm_tol.z_direction**2
        est = self._fit(r, b0, b1)
        # delays are searched where the window knows the gain (a silent channel: noise)
        rel, gains = self.settings.tolerances.max_relative_error, row.gain_columns
        known = {c for c, k in enumerate(gains) if est["sd"][k] <= rel * abs(1 + est["b"][k])}
        readings = []
        for lo in dict.fromkeys((b0, max(b0, b1 - max(1, (b1 - b0) // 4)))):
            base = est if lo == b0 else self._fit(r, lo, b1)
            blocks = [self.blocks[b][r] for b in range(lo, b1)]
            shift = best_shift(row.bank, blocks, row.nz, row.columns_of, base, q, _solve, known)
            fit = base if shift is None else {**shift[3], "shift": shift[:2]}
            if lo != b0:
                fit = {**fit, "since": self.block_ends[lo] - self.n_every * self._ts}
            readings.append((self._directions(row, fit), -len(readings), fit, shift))
        _, _, fit, shift = max(readings, key=lambda x: x[:2])
        self._split[r] = {}
        groups = {(c, s): k for k, (c, s, _) in enumerate(row.bank.layout)}
        for c in range(len(row.cols)):
            k = row.columns_of(c)[-1]  # the delay's column
            s = round(fit["b"][k] * _DELAY_STEP) if math.isfinite(fit["b"][k]) else 0
            if (c, s) in groups:
                self._split[r][c] = (groups[(c, s)], False)
        if shift is not None:
            self._split[r][shift[0]] = (shift[2], True)
        return est, fit

    def _directions(self, row: _Row, fit: dict) -> int:
        """How many directions the alarm level sees in ``fit`` of ``row``."""
        return sum(
            read_channel(self.model, row, (c, j), fit, self._alarm_tol)[part].get("verdict")
            in DIRECTIONS
            for c, j in enumerate(row.cols)
            for part in ("gain", "dynamics", "delay")
        )

    def _fit(self, r: int, b0: int, b1: int) -> dict:
        """Row ``r``'s least squares at the model over blocks [b0, b1) (`_solve`)."""
        S, raw, n, n_seg = _centred(self.blocks[b][r] for b in range(b0, b1))
        return _solve(S, self.rows[r].n_par - 1, n, n_seg, raw)

    def _channel(self, row: _Row, c: int, j: int, est: dict, tol: Tolerances, ts: float) -> dict:
        out = read_channel(self.model, row, (c, j), est, tol)
        alarm = read_channel(self.model, row, (c, j), est, self._alarm_tol)
        for part in ("gain", "dynamics", "delay"):
            if part in alarm:
                out[part]["alarm"] = alarm[part]["verdict"]
        return out

    # alarms ---------------------------------------------------------------------------

    def _judge(self, res: WindowResult) -> list[Alarm]:
        """The alarms this window raises, and the false-alarm rate its intervals imply."""
        tol, z_alarm = self.settings.tolerances, self._alarm_tol.z_direction
        ts, unit = self._ts, self.model.time_unit
        per_30_days = 30 * convert_time(24.0, "h", unit) / (self.n_every * ts)
        share = 0.0
        raised: list[Alarm] = []
        limits = {"gain": tol.gain, "dynamics": tol.time_constant,
                  "delay": tol.delay_samples * ts}  # fmt: skip
        candidates = []
        full: dict[str, tuple[dict, float | None]] = {}
        for ch in res.channels:
            for part, limit in limits.items():
                if "sd" in ch[part]:
                    share += false_alarm_share(ch[part]["sd"], limit, z_alarm)
            candidates += [(ch["output"], ch["input"], part, d)
                           for part, d in self._rule.candidates(ch, res.end)]  # fmt: skip
        for out in dict.fromkeys(c[0] for c in candidates):
            mine = [c for c in candidates if c[0] == out]
            # the change's start from the first candidate: the full diagnosis then looks
            # at the data since (a window that straddles a change fails its residual tests)
            key = mine[0][:3]
            since = self._rule.last_none.get(key, self.reference[1])
            start, _ = self._change_time(*self._where[key], since)
            if not self._rule.look(out, res.end, self.n_window * self._ts):
                continue  # nothing new since the last look refused them: they wait
            confirmed = self._confirm(start)
            if confirmed is None:
                continue  # too little data since the change yet: the candidates wait
            full[out] = (confirmed, start)
            new = self._confirmed_alarms(out, confirmed, res)
            new, quiet = self._costs.settle(new, self._pmr, self.tuning)
            raised, res.below_loss = raised + new, res.below_loss + quiet
            for o, i, part, direction in mine:
                if not self._rule.active((o, i, part)):
                    res.unconfirmed.append(f"{o}/{i} {part} {direction}")
                    if confirmed[(o, i)][part].get("verdict") != "inconclusive":
                        self._rule.rewind((o, i, part))  # the full fit contradicts it
            if new:
                self._rule.confirmed(out)
            elif any(not self._rule.active(c[:3]) for c in mine):
                self._rule.refused(out, start, res.end)  # looked at again later
        self._refresh(res, full)
        for row in res.rows:
            word = self._rule.noise(row)
            if word is not None:
                raised.append(
                    Alarm("noise", row["output"], None, "noise", word, res.end, None, None,
                          row["sigma_ratio"], (None, None), unit)
                )  # fmt: skip
        res.false_alarms_per_30_days = share * per_30_days
        self._settle(res, full, raised)
        return raised

    def _settle(
        self, res: WindowResult, full: dict[str, tuple[dict, float | None]], raised: list
    ) -> None:
        """The window's words: only confirmed directions. A row the full diagnosis looked
        at in this update takes its channels from it (``source``: the data since the
        change's estimated start). Elsewhere a parameter under an active alarm reads the
        alarm's direction, estimate and interval, and every other direction of the screen
        is withheld (``inconclusive``, the screen's word kept as ``screen_verdict``, its
        numbers as they are): it is a candidate until the full diagnosis confirms it.

        The screen is linearised at the model, so its directions hold only near it: on a
        furnace's O2/AIR, a delay 2 samples longer (τ 1.5 samples) read as gain ×1.24, τ
        ×3.4 and a delay 0.85 samples *shorter* once the windows had passed the change,
        and matched O2/FUEL as gain higher, while the confirmed alarm said delay longer;
        on a dryer a gain ×1.4 read `lower` 0.32 for three updates before the full
        diagnosis said `higher` 1.65. A new change is still screened and confirmed: the
        candidates are taken from the screen before its words are settled."""
        unit = self.model.time_unit
        alarms = {(a.output, a.input, a.parameter): a for a in (*self.alarms, *raised)
                  if a.kind == "model"}  # fmt: skip
        for k, ch in enumerate(res.channels):
            o, i = ch["output"], ch["input"]
            if o in full and (o, i) in full[o][0]:
                since = full[o][1]
                where = "the record kept" if since is None else f"the data since {since:g} {unit}"
                res.channels[k] = {**full[o][0][(o, i)], "source": f"full diagnosis of {where}"}
                continue
            off, since = ch["delay"].get("screen_shift_samples"), ch.get("screen_since")
            ch["source"] = (
                "screen (linearised at the model"
                + (f", its delay {off:+d} samples" if off else "")
                + (f", the data since {since:g} {unit}" if since is not None else "")
                + ")"
            )
            for part in ("gain", "dynamics", "delay"):
                word, active = ch[part].get("verdict"), self._rule.direction((o, i, part))
                if active is not None and (o, i, part) in alarms:
                    a, old = alarms[(o, i, part)], ch[part]
                    est, ci, _ = self._latest.get((o, i, part), (a.estimate, a.ci, None))
                    ch[part] = {**old, "verdict": active, _estimate_key(part, ch): est,
                                "ci": list(ci), "sd": None, "alarm": active,
                                "note": "the active alarm's diagnosis", "screen": old}  # fmt: skip
                    if part == "delay" and est is not None:
                        ch[part]["difference_samples"] = est / self._ts
                elif word in DIRECTIONS:
                    ch[part] |= {"verdict": "inconclusive", "screen_verdict": word,
                                 "note": "the screen's direction alone (linearised at the "
                                 "model): said once the full diagnosis confirms it"}  # fmt: skip
            words = [ch[p]["verdict"] for p in ("gain", "dynamics", "delay")]
            ch["mismatch"] = mismatch_of(*(w for w in words if w is not None))

    def _confirm(self, start: float | None) -> dict[tuple[str, str], dict] | None:
        """The full time-domain diagnosis of the data kept since ``start`` (the samples
        before it only run the model's responses in: its warm-up): its channels by
        (output, input); None when fewer than an eighth of a window lie after ``start``."""
        res = diagnose_since(self._raw, self.model, start, self.n_warm, self.n_window // 8,
                             self.settings.tolerances)  # fmt: skip
        if res is None:
            return None
        self._pmr = res
        return {(c["output"], c["input"]): c for c in res.channels()}

    def _refresh(self, res: WindowResult, full: dict) -> None:
        """A row with active model alarms and no candidate now is diagnosed again from the
        alarms' earliest start once the data since it are half as long again as at its last
        look, so that their readings follow the data (`_settle` shows them)."""
        keyed = {(a.output, a.input, a.parameter): a for a in self.alarms if a.kind == "model"}
        active = {k: a for k, a in keyed.items() if self._rule.active(k)}
        for out in dict.fromkeys(k[0] for k in active):
            mine = {k: a for k, a in active.items() if k[0] == out}
            start = min(a.raised_at if a.start is None else a.start for a in mine.values())
            last = self._looks.get(out, max(a.raised_at for a in mine.values()))
            if out in full or res.end - start < 1.5 * (last - start):
                continue
            self._looks[out] = res.end
            confirmed = self._confirm(start)
            if confirmed is None:
                continue
            full[out] = (confirmed, start)
            for o, i, part in mine:
                c = confirmed[(o, i)][part]
                est = next((c[n] for n in _ESTIMATES[part] if c.get(n) is not None), None)
                if est is not None:
                    self._latest[(o, i, part)] = (est, tuple(c["ci"]), res.end)

    def _confirmed_alarms(self, out: str, confirmed, res: WindowResult) -> list[Alarm]:
        """An alarm for each direction the full diagnosis finds in row ``out``."""
        if confirmed is None:
            return []
        unit = self.model.time_unit
        alarms = []
        for (o, i), c in confirmed.items():
            if o != out:
                continue
            for part, names in _ESTIMATES.items():
                direction = c[part]["verdict"]
                key = (o, i, part)
                if direction not in DIRECTIONS or self._rule.active(key):
                    continue
                self._rule.activate(key, direction)
                est = next((c[part][n] for n in names if c[part].get(n) is not None), None)
                since = self._rule.last_none.get(key, self.reference[1])
                # an integrator's pole has no column of the screen: its start is the row's
                where = self._where.get(key) or self._where.get((o, i, "gain"))
                start, span = self._change_time(*where, since)
                alarms.append(
                    Alarm("model", o, i, part, direction, res.end, start, span, est,
                          tuple(c[part]["ci"]), unit, key not in self._rule.last_none)
                )  # fmt: skip
        return alarms

    def _change_time(
        self, r: int, k: int, since: float
    ) -> tuple[float | None, tuple[float, float] | None]:
        """When parameter ``k`` of row ``r`` most likely changed (`change_time`), from the
        blocks since one window before ``since`` (the last update that still saw it within
        the tolerance). A delay the screen reads a whole sample or more from the model's,
        or any parameter of a channel read at a shifted delay, is split at the column of
        that shift (`change_pieces`)."""
        first = since - self.n_window * self._ts
        b0 = next((b for b, end in enumerate(self.block_ends) if end > first), 0)
        b0 = min(b0, max(len(self.blocks) - 2, 0))
        row = self.rows[r]
        blocks = [self.blocks[b][r] for b in range(b0, len(self.blocks))]
        c = row.params[k].channel
        group, shifted = self._split[r].get(c, (None, False))
        if group is not None and (shifted or row.params[k].kind == "delay"):
            blocks = change_pieces(blocks, row.bank, row.nz, row.columns_of(c)[0], group)
            k = row.nz
        ends = self.block_ends[b0:]
        return change_time(blocks, ends, k, row.n_par, self.n_every * self._ts)

    # the record in one go -------------------------------------------------------------------

    def run(self, record: Record) -> list[WindowResult]:
        """Feed a whole record (a batch run; the same windows as feeding it in pieces); its
        MPC tuning costs the alarms if the monitor was given none."""
        if self.tuning is None:
            self.tuning = record.tuning
        if record.model.input_names != self.model.input_names or (
            record.model.output_names != self.model.output_names
        ):
            raise DataError("monitor: the record's variables are not the model's")
        done: list[WindowResult] = []
        for n, seg in enumerate(record.segment_slices()):
            if n:
                self.gap()
            done += self.feed(record.u[seg], record.y[seg], record.time[seg])
        return done
