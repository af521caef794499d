"""A run's end-of-run numbers computed as its ticks go by: for a ring History.

A ring History (core/history.py) holds only the last seconds of a run, so its metrics, claims,
friction-cone use and loop timing cannot be computed from its arrays at the end. A `Digest` is
told every block of ticks as the loop writes them (`pipeline.runner.run`'s `rows`), with the
events so far, and keeps only what those numbers need: first times, running extrema and sums,
each robot's candidates for a settling time, the 2.5 s before the steady window's end and the
ticks of the claims' declared windows (bounded by the experiment's `expect:`, not by the run).
Its memory does not grow with the run, except the loop timing columns of a wall-clock run (16
bytes a tick: exact percentiles need them all). The settling candidates are the ticks whose
|F - F_r| exceeds every later tick's; while a robot's F_r stays what it was at the first tick
(every built-in controller's), the band is known and candidates below it are dropped: a
handful. A controller whose F_r changes during the run keeps every candidate from then on (a
smoothly converging force: one per tick), and a band below the one known before the change
(a smaller final F_r) can miss candidates dropped before it.

The arrays' functions (analysis/metrics.py, claims.py, contacts.py, grasp.py; core/timing.py)
stay the readable reference, used by `coopgrasp report` on the log and for runs that keep
their whole History; tests/analysis/test_digest.py holds the digest to them: the same numbers
(bit for bit, but the mean separation: an exact sum, not numpy's pairwise one, 1e-15 apart).

It relies on the loop's order: an event is known before the ticks at and after its time are
given (the loop drains events within their tick and gives the ticks at the next flush).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from coopgrasp.analysis import grasp as _grasp
from coopgrasp.analysis import metrics as _metrics
from coopgrasp.analysis.claims import ClaimResult, WindowFigures, judge_claims
from coopgrasp.analysis.contacts import ConeUsage
from coopgrasp.analysis.grasp import LOST_EVENT, GraspLoss
from coopgrasp.config.claims import ExpectConfig, GraspHeldClaim
from coopgrasp.control.bounds import TimeConstant

_STOP = "safety.safe_stop"
_WITHDRAW = "withdraw_support"
#: the steady window's rows are kept this long before the newest (its span is 2 s)
_TAIL_S = 2.5


class Settling:
    """Candidates for "the last tick whose |error| exceeds the band" of one robot over one
    segment of ticks, for any band (F_r, hence the band, is known only at the end): the ticks
    whose |error| exceeds every later one's, kept with the time of the tick after each."""

    def __init__(self) -> None:
        self.v = np.zeros(0)  # |error| of the candidates, decreasing
        self.t_next = np.zeros(0)  # time of the tick after each (NaN: the segment's last)
        self.first_t: float | None = None  # the segment's first time
        self.size = 0  # ticks in the segment

    def add(self, t: np.ndarray, err: np.ndarray) -> None:
        """The next ticks of the segment: times (s) and errors."""
        m = len(t)
        if m == 0:
            return
        if self.first_t is None:
            self.first_t = float(t[0])
        if self.t_next.size and np.isnan(self.t_next[-1]):
            self.t_next[-1] = t[0]
        v = np.abs(err)
        v[np.isnan(v)] = -np.inf  # NaN is never outside a band
        later = np.maximum.accumulate(v[::-1])[::-1]  # max of v[i:]
        keep = v > np.append(later[1:], -np.inf)  # above every later one of the block
        alive = np.count_nonzero(self.v > later[0])  # a prefix: the values decrease
        self.v = np.concatenate([self.v[:alive], v[keep]])
        self.t_next = np.concatenate([self.t_next[:alive], np.append(t[1:], np.nan)[keep]])
        self.size += m

    def prune(self, floor: float) -> None:
        """Forget the candidates no band at or above `floor` can see (|error| <= floor)."""
        alive = np.count_nonzero(self.v > floor)  # a prefix
        if alive < self.v.size:
            self.v, self.t_next = self.v[:alive], self.t_next[:alive]

    def time(self, band: float) -> float | None:
        """metrics.settling_time of the segment: the first time after which |error| stays
        within `band` to the segment's end (None: never)."""
        if self.size == 0:
            return None
        over = np.flatnonzero(self.v > band)
        if over.size == 0:
            return self.first_t
        t = self.t_next[over[-1]]
        return None if np.isnan(t) else float(t)


class _Segments:
    """Ticks split where some events happen (a tick at or after an event's time starts the
    next segment), with each robot's `Settling` per segment."""

    def __init__(self, names: set[str], n: int, distinct: bool, band: Any = None) -> None:
        """names: the events that start a segment (`distinct`: one per time); band(F_r) -> the
        band a settling time is judged against, of the robots' F_r (N) at the run's end, if
        only one is asked (candidates below it are forgotten while F_r stays the same)."""
        self.names, self.n, self.distinct, self.band = names, n, distinct, band
        self.wanted: set[int] | None = None  # the segments asked for (None: all)
        self.starts: list[float] = [-np.inf]
        self.parts: list[list[Settling]] = [[Settling() for _ in range(n)]]
        self.peak = np.full(n, -np.inf)  # max force over the first segment
        self.any_first = False

    def event(self, e: Any, wanted: bool = True) -> None:
        """An event: a segment starts at its time if it is one of `names` (`wanted`: its
        settling times will be asked for)."""
        if e.name not in self.names:
            return
        if self.distinct and e.t_s in self.starts:  # (another event began it: the same tick)
            s = self.starts.index(e.t_s)
        else:
            self.starts.append(e.t_s)
            self.parts.append([Settling() for _ in range(self.n)])
            s = len(self.parts) - 1
        if wanted and self.wanted is not None:
            self.wanted.add(s)

    def add(self, t: np.ndarray, f: np.ndarray, err: np.ndarray, fr: np.ndarray | None) -> None:
        """The next ticks: times (s), forces, errors F - F_r (N); fr: each robot's F_r if it
        has not changed in the run so far (None: it has)."""
        seg = np.searchsorted(np.asarray(self.starts), t, side="right") - 1  # nondecreasing
        floors = None if fr is None or self.band is None else self.band(np.abs(fr))
        cuts = np.searchsorted(seg, np.arange(seg[0], seg[-1] + 2))
        for s, a, b in zip(range(int(seg[0]), int(seg[-1]) + 1), cuts[:-1], cuts[1:], strict=True):
            if a == b:
                continue
            mask = slice(int(a), int(b))
            if self.wanted is None or s in self.wanted:
                for i, part in enumerate(self.parts[s]):
                    part.add(t[mask], err[mask, i])
                    if floors is not None:
                        part.prune(float(floors[i]))
            if s == 0:
                self.peak = np.maximum(self.peak, np.max(f[mask], axis=0))
                self.any_first = True

    def times(self, s: int, bands: np.ndarray) -> list[float | None]:
        return [part.time(float(b)) for part, b in zip(self.parts[s], bands, strict=True)]


class _Extrema:
    """Running max / min (NaN-propagating, as np.max), the first value and whether any
    value was seen, of a column set."""

    def __init__(self, n: int) -> None:
        self.max = np.full(n, -np.inf)
        self.min = np.full(n, np.inf)
        self.any = False

    def add(self, x: np.ndarray) -> None:
        if len(x):
            self.max = np.maximum(self.max, np.max(x, axis=0))
            self.min = np.minimum(self.min, np.min(x, axis=0))
            self.any = True


class _Loss:
    """grasp.grasp_loss followed tick by tick from its start (the later of every finger's
    first touch and the support's withdrawal)."""

    def __init__(self, claim: GraspHeldClaim) -> None:
        self.claim = claim
        self.start: int | None = None  # the tick the judgement starts at
        self.ticks: int | None = None  # lost_for_s in ticks (from the first two ticks' dt)
        self.pending: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []

    def restart(self, k: int) -> None:
        self.start, self.z0 = k, None
        self.run_start, self.run_len = 0, 0
        self.k_force: int | None = None
        self.force_t, self.force_robot = 0.0, 0
        self.k_drop: int | None = None
        self.drop_t = 0.0
        self.z_finite, self.max_drop = True, -np.inf
        self.pending = []

    def add(self, k0: int, t: np.ndarray, near: np.ndarray, ratio: np.ndarray, z: np.ndarray):
        """Ticks k0.. of the judgement: times (tc), any finger near zero, true/F_r, object z."""
        if self.z0 is None and len(z):
            self.z0 = float(z[0])
        if len(z):
            drop = self.z0 - z
            self.max_drop = max(self.max_drop, float(np.max(drop)))
            if not np.isfinite(z).all():
                self.z_finite = False
            if self.k_drop is None:
                over = np.flatnonzero(drop > self.claim.max_drop_m)
                if over.size:
                    self.k_drop, self.drop_t = k0 + int(over[0]), float(t[over[0]])
        if self.ticks is None:
            self.pending.append((k0, t, near, ratio))
        else:
            self._runs(k0, t, near, ratio)

    def set_dt(self, dt: float) -> None:
        if self.ticks is None:
            self.ticks = max(1, int(round(self.claim.lost_for_s / dt)))
            for args in self.pending:
                self._runs(*args)
            self.pending = []

    def _runs(self, k0: int, t: np.ndarray, near: np.ndarray, ratio: np.ndarray) -> None:
        """The first run of `ticks` consecutive ticks with a finger near zero (a run that
        reaches the block's end is carried into the next block)."""
        if self.k_force is not None or not len(near):
            return
        assert self.ticks is not None
        edges = np.diff(np.concatenate(([0], near.view(np.int8), [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        carry = self.run_len > 0
        for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
            if a == 0 and carry:
                length = self.run_len + b
            else:
                self.run_start, self._t_start = k0 + a, float(t[a])
                self._ratio_start = ratio[a].copy()
                length = b - a
            if length >= self.ticks:
                self.k_force, self.force_t = self.run_start, self._t_start
                below = self._ratio_start < self.claim.lost_force_fraction
                self.force_robot = int(np.argmax(below))
                return
            self.run_len = length
        if not (len(ends) and ends[-1] == len(near)):
            self.run_len = 0

    def result(self, names: list[str]) -> GraspLoss | None:
        c = self.claim
        k_drop = self.k_drop if self.z_finite else None
        if self.k_force is None and k_drop is None:
            return None
        if k_drop is None or (self.k_force is not None and self.k_force <= k_drop):
            return GraspLoss(
                self.force_t,
                f"{names[self.force_robot]}'s true force below "
                f"{c.lost_force_fraction * 100:.0f} % of F_r for {c.lost_for_s:.2f} s",
            )
        return GraspLoss(
            self.drop_t,
            f"the object dropped {self.max_drop * 1e3:.1f} mm "
            f"(more than {c.max_drop_m * 1e3:.1f} mm)",
        )


class _Hold:
    """The object's height and H over "holding" ticks (metrics' slip and max H in hold)."""

    def __init__(self) -> None:
        self.z0: float | None = None
        self.zmin = np.inf
        self.any = False
        self.sep = _Extrema(1)

    def add(self, z: np.ndarray, sep_touching: np.ndarray) -> None:
        if len(z):
            if self.z0 is None:
                self.z0 = float(z[0])
            self.zmin = np.minimum(self.zmin, np.min(z))
            self.any = True
        self.sep.add(sep_touching[:, None])


class _Cone:
    """contacts.cone_usage followed from its start (the later of every finger's first
    touch, or tick 0, and the support's withdrawal): each robot's first largest fraction."""

    def __init__(self, n: int) -> None:
        self.start = -1
        self.worst = np.full(n, np.nan)
        self.at = np.zeros(n)
        self.any_finite = False  # over the whole run: None without any contact force

    def restart(self, k: int) -> None:
        self.start = k
        self.worst[:] = np.nan

    def add(self, t: np.ndarray, frac: np.ndarray) -> None:
        for i in range(frac.shape[1]):
            col = frac[:, i]
            if not np.isfinite(col).any():
                continue
            k = int(np.nanargmax(col))
            if not (col[k] <= self.worst[i]):  # the first largest: a later tie does not win
                self.worst[i], self.at[i] = col[k], t[k]


class Digest(WindowFigures):
    """The end-of-run numbers of one run, from its ticks as they are written (see the module
    docstring); `rows` is the loop's callback (pipeline.runner.run(rows=...))."""

    def __init__(
        self,
        robot_names: list[str],
        width_m: float | None,
        expect: ExpectConfig | None = None,
        friction: float | None = None,
        rate_hz: float = 1000.0,
        wall_clock: bool = False,
        time_constant: TimeConstant | None = None,
        axis: np.ndarray | None = None,
    ) -> None:
        n = len(robot_names)
        self.axis = axis  # the grasp axis (metrics.grasp_axis): tilt and spin about it
        self.time_constant = time_constant  # the claims' tau (control.bounds)
        self.names, self.width_m, self.n = list(robot_names), width_m, n
        self.expect = expect or ExpectConfig()
        self.friction, self.rate_hz, self.wall_clock = friction, rate_hz, wall_clock
        self.done = 0  # ticks taken
        self._events: list[Any] = []  # the events taken
        self._latest: list[Any] = []  # the events as last told
        self._history: Any = None
        self._t01: list[float] = []  # the first two ticks' times (claims' and grasp's dt)
        self._t01_cut: list[float] = []
        self._metrics_init(n)
        self._claims_init(n)
        self._wall: list[np.ndarray] = []
        self._busy: list[np.ndarray] = []
        self._due: list[np.ndarray] = []  # the ticks' t_ns: their periods' deadlines
        self._timing_kept = 0

    def _metrics_init(self, n: int) -> None:
        """What compute_metrics needs: the ticks before the first safe stop (`cut`)."""
        self.cut_s = np.inf  # ticks at or after this (metrics' time) are after the stop
        self.n_cut = 0
        band = _metrics.BAND
        self.m_seg = _Segments(
            set(_metrics.PERTURBATIONS),
            n,
            distinct=False,
            band=lambda fr: band * np.maximum(fr, 1e-9),
        )
        self.first_contact: list[float | None] = [None] * n
        self.peak = _Extrema(n)
        self.last: dict[str, Any] = {}  # the last cut tick's force, true force, F_r, sep, obj
        self.tail: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (t, F, F_r)
        self.first_obj: np.ndarray | None = None
        self.q0: np.ndarray | None = None
        self.tilt = -np.inf
        self.spin = -np.inf
        self.obj_finite = True
        self.sep_contact = _Extrema(1)
        self.sep_sum = (0.0, 0.0)  # exact sum (two floats) and count of H while touching
        self.sep_count = 0
        self.withdraw_m: float | None = None  # the first withdrawal's time
        self.withdraw_min = np.inf  # the earliest withdrawal's time (grasp's)
        # "hold" before a withdrawal is known is every tick; after, from the withdrawal on
        self.hold_all, self.hold_w = _Hold(), _Hold()
        self.loss_m = _Loss(GraspHeldClaim())
        self.touched_cut: int | None = None  # the first tick every finger touches
        self.w_tick_cut: int | None = None  # the first cut tick at the withdrawal (grasp's)

    def _claims_init(self, n: int) -> None:
        """What check_claims needs: every tick."""
        e = self.expect
        settle, recover = e.settling, e.recovery
        s_band = settle.band_fraction if settle is not None else 0.0
        # a safe stop ends what the claims judge, as it ends the metrics' run
        self.c_seg = _Segments(
            {*_metrics.PERTURBATIONS, _STOP}, n, distinct=False, band=lambda fr: s_band * fr
        )
        self.c_seg.wanted = {0}  # the claim: before the first perturbation
        after = {recover.after_event} if recover is not None else set()
        r_band = recover.band_fraction if recover is not None else 0.0
        self.r_seg = _Segments(
            {*_metrics.PERTURBATIONS, _STOP} | after,
            n,
            distinct=True,
            band=lambda fr: r_band * fr,
        )
        self.r_seg.wanted = set()  # the segments after each `after_event`
        self.fr_first: np.ndarray | None = None  # each robot's F_r at the first tick
        self.fr_constant = True  # ... and at every tick since
        self.recovery_starts: list[float] = []
        self.perturb: list[float] = []
        self.stops: list[float] = []  # the safe stops' times
        self.n_all = 0
        self.fref_last = np.ones(n)
        self.peak_all = _Extrema(n)
        self.true_all = _Extrema(n)
        self.true_finite = np.ones(n, bool)
        self.sep_finite = False
        self.sep_hold_all, self.sep_hold_w = _Extrema(1), _Extrema(1)
        self.withdraw_c: float | None = None
        self.loss_c = _Loss(e.grasp_held or GraspHeldClaim())
        self.touched_all: int | None = None
        self.w_tick_all: int | None = None
        self.w_tick_first: int | None = None  # cone_usage's (withdrawn[0], no epsilon)
        self.cone = _Cone(n)
        # the declared windows' ticks: (t, the signal, F_r)
        self.windows: dict[tuple[str, float, float], list[tuple[np.ndarray, ...]]] = {}
        for c in e.force_error_rms:
            self.windows.setdefault((c.signal, *c.window_s), [])
        if e.true_force is not None:
            for a, b in e.true_force.windows_s:
                self.windows.setdefault(("true", a, b), [])

    # --- the loop's side ---------------------------------------------------------------------

    def rows(self, history: Any, upto: int, events: list[Any]) -> None:
        """Ticks [.., upto) of `history` are written; `events`: the run's events so far. They
        are taken half a History at a time (the rest when a number is asked for): a block's
        numpy calls cost about the same for 250 ticks as for 2000."""
        self._history, self._latest = history, events
        if upto - self.done < history.rows // 2:
            return
        self._take(history, upto, events)

    def _take(self, history: Any, upto: int, events: list[Any]) -> None:
        for e in events[len(self._events) :]:
            self._event(e)
        self._events = list(events)
        if self.wall_clock:  # the ticks before the last: their busy time is written
            self._keep_timing(upto - 1)
        if upto <= self.done:
            return
        h = history
        for k0, rows in h.segments(self.done, upto):
            self._block(
                k0,
                h.t_ns[rows],
                {
                    "f": h.force[rows],
                    "fr": h.force_ref[rows],
                    "ft": h.force_true[rows],
                    "sep": h.separation[rows],
                    "obj": h.object[rows],
                    "quat": h.object_quat[rows],
                    "cn": h.contact_normal[rows],
                    "ct": h.contact_tangential[rows],
                },
            )
        self.done = upto

    def _keep_timing(self, upto: int) -> None:
        h = self._history
        if h is None or upto <= self._timing_kept:
            return
        for _, rows in h.segments(self._timing_kept, upto):
            self._wall.append(h.wall_ns[rows].copy())
            self._busy.append(h.busy_ns[rows].copy())
            self._due.append(h.t_ns[rows].copy())
        self._timing_kept = upto

    def _event(self, e: Any) -> None:
        if e.name == _STOP:
            self.cut_s = min(self.cut_s, e.t_s - 1e-12)
            self.stops.append(e.t_s)
        if e.name in _metrics.PERTURBATIONS:
            self.perturb.append(e.t_s)
        if e.name == _WITHDRAW:
            if self.withdraw_m is None:
                self.withdraw_m = e.t_s
            if self.withdraw_c is None:
                self.withdraw_c = e.t_s
            self.withdraw_min = min(self.withdraw_min, e.t_s)
        if self.expect.recovery is not None and e.name == self.expect.recovery.after_event:
            self.recovery_starts.append(e.t_s)
        self.m_seg.event(e)
        self.c_seg.event(e, wanted=False)
        after = self.expect.recovery.after_event if self.expect.recovery is not None else None
        self.r_seg.event(e, e.name == after)

    def _block(self, k0: int, t_ns: np.ndarray, a: dict[str, np.ndarray]) -> None:
        """Ticks k0.. (contiguous History rows): the claims' view of every tick, the metrics'
        of those before the first safe stop."""
        tm = t_ns / 1e9  # compute_metrics' times (divided)
        tc = t_ns * 1e-9  # History.t_s: the claims', grasp_loss's and cone_usage's
        self._t01 += [float(t) for t in tc[: max(0, 2 - len(self._t01))]]
        self._claims_block(k0, tc, a)
        cut = int(np.searchsorted(tm, self.cut_s, side="left"))  # ticks before the stop
        if cut:
            self._metrics_block(k0, tm[:cut], tc[:cut], {k: v[:cut] for k, v in a.items()})

    def _metrics_block(
        self, k0: int, tm: np.ndarray, tc: np.ndarray, a: dict[str, np.ndarray]
    ) -> None:
        f, fr, ft, obj = a["f"], a["fr"], a["ft"], a["obj"]
        self.n_cut += len(tm)
        self._t01_cut += [float(t) for t in tc[: max(0, 2 - len(self._t01_cut))]]
        self.m_seg.add(tm, f, f - fr, self._fr_if_constant(fr))
        touching = f > _metrics.CONTACT * np.maximum(fr, 1e-3)
        for i in range(self.n):
            if self.first_contact[i] is None:
                hit = np.flatnonzero(touching[:, i])
                if hit.size:
                    self.first_contact[i] = float(tm[hit[0]])
        self.peak.add(f)
        self.last = {
            "f": f[-1].copy(),
            "ft": ft[-1].copy(),
            "fr": fr[-1].copy(),
            "sep": float(a["sep"][-1]),
            "obj": obj[-1].copy(),
            "t": float(tm[-1]),
            "tc": float(tc[-1]),
        }
        self._tail(tm, f, fr)
        if self.first_obj is None:
            self.first_obj, self.q0 = obj[0].copy(), a["quat"][0].copy()
        if not np.isfinite(obj).all():
            self.obj_finite = False
        quat = np.vstack([self.q0[None], a["quat"]])  # as compute_metrics: from the first
        if self.axis is None:
            self.tilt = np.maximum(self.tilt, np.max(_metrics.tilt_deg(quat)[1:]))
        else:
            tilt, spin = _metrics.tilt_spin_deg(quat, self.axis)
            self.tilt = np.maximum(self.tilt, np.max(tilt[1:]))
            self.spin = np.maximum(self.spin, np.max(spin[1:]))
        contact = np.all(touching, axis=1)
        sep = a["sep"]
        if self.width_m is not None:
            held = sep[contact]
            self.sep_contact.add(held[:, None])
            hi, lo = self.sep_sum
            total = math.fsum([hi, lo, *held.tolist()])
            self.sep_sum = (total, math.fsum([hi, lo, *held.tolist(), -total]))
            self.sep_count += held.size
        self.hold_all.add(obj[:, 2], sep[contact])
        if self.withdraw_m is not None:
            hold = tm >= self.withdraw_m
            self.hold_w.add(obj[hold, 2], sep[contact & hold])
        self._losses(k0, tc, f, fr, ft, obj)

    def _tail(self, tm: np.ndarray, f: np.ndarray, fr: np.ndarray) -> None:
        """The ticks the steady window can hold: up to the first perturbation, the last 2.5 s."""
        if self.perturb:
            keep = tm <= min(self.perturb)
            tm, f, fr = tm[keep], f[keep], fr[keep]
        if not len(tm):
            return
        self.tail.append((tm.copy(), f.copy(), fr.copy()))
        newest = float(tm[-1])
        while self.tail and self.tail[0][0][-1] < newest - _TAIL_S:
            self.tail.pop(0)

    def _losses(self, k0, tc, f, fr, ft, obj) -> None:
        """Both grasp-loss judgements (the metrics' and the grasp_held claim's)."""
        touching = f > _grasp.CONTACT * np.maximum(fr, 1e-3)
        every = np.all(touching, axis=1)
        if self.touched_cut is None:
            hit = np.flatnonzero(every)
            if hit.size:
                self.touched_cut = k0 + int(hit[0])
        if self.w_tick_cut is None and self.withdraw_min < np.inf:
            hit = np.flatnonzero(tc >= self.withdraw_min - 1e-12)
            if hit.size:
                self.w_tick_cut = k0 + int(hit[0])
        if len(self._t01_cut) == 2:
            dt = self._t01_cut[1] - self._t01_cut[0]
            self.loss_m.set_dt(dt)
            self.loss_c.set_dt(dt)
        if self.touched_cut is None:
            return
        target = max(self.touched_cut, self.w_tick_cut or 0)
        true = np.array(ft, dtype=float)
        unknown = ~np.isfinite(true)
        true[unknown] = f[unknown]
        fref = np.maximum(fr, 1e-3)
        for loss in (self.loss_m, self.loss_c):
            if loss.start is None or target > loss.start:
                loss.restart(target)
            j = max(0, loss.start - k0)
            near = np.any(true[j:] < loss.claim.lost_force_fraction * fref[j:], axis=1)
            loss.add(k0 + j, tc[j:], near, true[j:] / fref[j:], obj[j:, 2])

    def _fr_if_constant(self, fr: np.ndarray) -> np.ndarray | None:
        """Each robot's F_r while it has stayed the same since the first tick (None since it
        changed): a settling band is then known before the run's end."""
        return self.fr_first if self.fr_constant else None

    def _claims_block(self, k0: int, tc: np.ndarray, a: dict[str, np.ndarray]) -> None:
        f, fr, ft, sep = a["f"], a["fr"], a["ft"], a["sep"]
        self.n_all += len(tc)
        self.fref_last = np.abs(fr[-1])
        self.tc_last = float(tc[-1])
        err = f - fr
        if self.fr_first is None:
            self.fr_first = fr[0].copy()
        if self.fr_constant and not (fr == self.fr_first).all():
            self.fr_constant = False  # candidates below a band are kept from now on
        if self.expect.settling is not None:
            self.c_seg.add(tc, f, err, self._fr_if_constant(fr))
        if self.expect.recovery is not None:
            self.r_seg.add(tc, f, err, self._fr_if_constant(fr))
        self.peak_all.add(f)
        self.true_all.add(ft)
        self.true_finite &= np.isfinite(ft).all(axis=0)
        every = np.all(f > _grasp.CONTACT * np.maximum(fr, 1e-3), axis=1)
        if np.isfinite(sep).any():
            self.sep_finite = True
        self.sep_hold_all.add(sep[every][:, None])
        if self.withdraw_c is not None:
            self.sep_hold_w.add(sep[every & (tc >= self.withdraw_c)][:, None])
        for (signal, lo, hi), parts in self.windows.items():
            win = (tc >= lo) & (tc <= hi)
            if win.any():
                parts.append(((f if signal == "measured" else ft)[win].copy(), fr[win].copy()))
        self._cone_block(k0, tc, every, a)

    def _cone_block(self, k0: int, tc: np.ndarray, every: np.ndarray, a: dict) -> None:
        normal = a["cn"]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = a["ct"] / normal
        ratio[~(normal > 0)] = np.nan
        if np.isfinite(ratio).any():
            self.cone.any_finite = True
        if self.friction is None or self.friction <= 0:
            return
        if self.touched_all is None:
            hit = np.flatnonzero(every)
            if hit.size:
                self.touched_all = k0 + int(hit[0])
        if self.w_tick_first is None and self.withdraw_c is not None:
            hit = np.flatnonzero(tc >= self.withdraw_c)
            if hit.size:
                self.w_tick_first = k0 + int(hit[0])
        target = max(self.touched_all or 0, self.w_tick_first or 0)
        if target > self.cone.start:
            self.cone.restart(target)
        j = max(0, self.cone.start - k0)
        self.cone.add(tc[j:], ratio[j:] / self.friction)

    # --- the numbers -------------------------------------------------------------------------

    def _catch_up(self) -> None:
        """Take the ticks written since the last call (the loop's last flush period) and the
        events since, and the loop timing's last tick."""
        h = self._history
        if h is not None:
            self._take(h, h.count, self._latest)
            if self.wall_clock:
                self._keep_timing(h.count)

    def _loss(self, tracker: _Loss) -> GraspLoss | None:
        for e in self._events:
            if e.name == LOST_EVENT:  # the loop's own verdict (pipeline/truth.py): since when
                since = float(e.values.get("since_s", e.t_s))
                return GraspLoss(since, f"{LOST_EVENT} event: {e.values.get('message', '')}")
        n = self.n_cut
        if self.touched_cut is None:
            t_end = self.last["tc"] if n else 0.0
            return GraspLoss(t_end, "the fingers never all touched the object")
        if self.withdraw_min < np.inf and self.w_tick_cut is None:
            return None  # stopped or ended before the grasp had to hold the object
        tracker.set_dt(self._t01_cut[1] - self._t01_cut[0] if n > 1 else 1.0)
        return tracker.result(self.names)

    def metrics(self) -> _metrics.RunMetrics:
        """metrics.compute_metrics of the run."""
        self._catch_up()
        n, events, last = self.n_cut, self._events, self.last
        stops = [e.t_s for e in events if e.name == _STOP]
        perturb = sorted(e.t_s for e in events if e.name in _metrics.PERTURBATIONS)
        withdrawn = [e.t_s for e in events if e.name == _WITHDRAW]
        end_s = last["t"] if n else 0.0
        until = perturb[0] if perturb else np.inf
        w_end = min(until, end_s)
        w_start = max(0.0, w_end - 2.0)
        if self.tail:
            t = np.concatenate([p[0] for p in self.tail])
            f = np.concatenate([p[1] for p in self.tail])
            fref = np.concatenate([p[2] for p in self.tail])
        else:
            t, f, fref = np.zeros(0), np.zeros((0, self.n)), np.zeros((0, self.n))
        steady = (t >= w_start) & (t <= w_end)
        out = []
        for i, name in enumerate(self.names):
            fr = float(last["fr"][i]) if n else 0.0
            err = (f[:, i] - fref[:, i])[steady]
            band = _metrics.BAND * max(abs(fr), 1e-9)
            recovery = []
            for k, tp in enumerate(perturb):
                settled = self.m_seg.parts[k + 1][i].time(band)
                recovery.append(None if settled is None else settled - tp)
            pre_peak = float(self.m_seg.peak[i]) if self.m_seg.any_first else 0.0
            out.append(
                _metrics.ForceMetrics(
                    robot=name,
                    force_ref_n=fr,
                    first_contact_s=self.first_contact[i],
                    settling_time_s=self.m_seg.parts[0][i].time(band),
                    overshoot_percent=_metrics.overshoot_percent(pre_peak, fr),
                    steady_state_error_n=float(np.mean(err)) if err.size else float("nan"),
                    steady_state_rms_n=float(np.sqrt(np.mean(err**2)))
                    if err.size
                    else float("nan"),
                    peak_force_n=float(self.peak.max[i]) if n else 0.0,
                    final_force_n=float(last["f"][i]) if n else 0.0,
                    final_true_force_n=float(last["ft"][i]) if n else 0.0,
                    recovery_s=recovery,
                )
            )
        sep = self.width_m is not None
        hold = self.hold_w if withdrawn else self.hold_all
        z0 = (hold.z0 if hold.any else float(self.first_obj[2])) if n else 0.0
        slip = max(0.0, z0 - float(hold.zmin)) if hold.any else 0.0
        if n and not self.obj_finite:  # hardware: nobody measures the object
            slip = float("nan")
        loss = self._loss(self.loss_m)
        contact = self.sep_contact
        return _metrics.RunMetrics(
            forces=out,
            steady_window_s=(w_start, w_end),
            final_separation_m=last["sep"] if sep and n else None,
            min_separation_m=float(contact.min[0]) if sep and contact.any else None,
            mean_separation_m=math.fsum(self.sep_sum) / self.sep_count
            if sep and contact.any
            else None,
            max_separation_in_hold_m=float(hold.sep.max[0]) if sep and hold.sep.any else None,
            width_m=self.width_m,
            slip_m=slip,
            object_displacement_m=float(np.linalg.norm(last["obj"] - self.first_obj)) if n else 0.0,
            grasp_held=loss is None,
            grasp_lost_s=None if loss is None else loss.t_s,
            grasp_lost_reason="" if loss is None else loss.reason,
            perturbations_s=perturb,
            stopped_s=min(stops) if stops else None,
            max_tilt_deg=float(self.tilt) if n else None,
            max_spin_deg=float(self.spin) if n and self.axis is not None else None,
        )

    # --- the claims' figures (claims.ArrayFigures' interface) ----------------------------------

    def claims(self) -> list[ClaimResult]:
        """claims.check_claims of the run against the digest's `expect`."""
        self._catch_up()
        return judge_claims(self.expect, self, self.width_m, self.friction, self.time_constant)

    @property
    def end_s(self) -> float:
        n, t = self.n_all, self._t01
        return self.tc_last + (t[1] - t[0] if n > 1 else 0.0) if n else 0.0

    @property
    def fr(self) -> np.ndarray:
        return self.fref_last if self.n_all else np.ones(self.n)

    @property
    def until(self) -> float:
        return min([*self.perturb, *self.stops], default=np.inf)

    def first_contacts(self) -> list[float | None]:
        self._catch_up()
        return list(self.first_contact)

    def grasp_loss(self, claim: Any) -> GraspLoss | None:
        return self._loss(self.loss_c)

    def settling(self, band_fraction: float) -> list[float | None]:
        return self.c_seg.times(0, band_fraction * self.fr)

    def recovery(self, after_event: str, band_fraction: float) -> list[tuple[float, list]]:
        starts = sorted(e.t_s for e in self._events if e.name == after_event)
        out = []
        for tp in starts:
            s = self.r_seg.starts.index(tp)
            times = self.r_seg.times(s, band_fraction * self.fr)
            out.append((tp, [None if v is None else v - tp for v in times]))
        return out

    def separation(self, width_m: float | None) -> tuple[str, float | None]:
        withdrawn = any(e.name == _WITHDRAW for e in self._events)
        hold = self.sep_hold_w if withdrawn else self.sep_hold_all
        if width_m is None or not self.sep_finite:
            return "undefined", None
        if not hold.any:
            return "never", None
        return "held", float(hold.max[0])

    def peaks(self) -> list[float]:
        return [float(v) if self.n_all else 0.0 for v in self.peak_all.max]

    def _window(self, window: tuple[float, float], signal: str) -> tuple[np.ndarray, ...]:
        parts = self.windows[(signal, *window)]
        if not parts:
            return np.zeros((0, self.n)), np.zeros((0, self.n))
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    def cone_usage(self) -> list[ConeUsage] | None:
        """contacts.cone_usage of the run (the object's friction as given)."""
        self._catch_up()
        if self.friction is None or self.friction <= 0 or not self.cone.any_finite:
            return None
        out = []
        for i, name in enumerate(self.names):
            worst = self.cone.worst[i]
            if worst != worst:
                out.append(ConeUsage(name, None, None, None))
            else:
                worst = float(worst)
                out.append(ConeUsage(name, worst, float(self.cone.at[i]), 1.0 - worst))
        return out

    # --- the rest of the summary ---------------------------------------------------------------

    def loop_timing(self) -> Any:
        """core.timing.loop_timing of a wall-clock run (None: not one, or under two ticks)."""
        from coopgrasp.core.timing import loop_timing

        self._catch_up()
        if not self.wall_clock or not self._wall:
            return None
        wall, busy, due = (np.concatenate(a) for a in (self._wall, self._busy, self._due))
        return loop_timing(wall, busy, self.rate_hz, due)

    def true_peak(self, i: int) -> float:
        """Robot i's largest true force over the run (0 where it is not known at every tick)."""
        self._catch_up()
        ok = self.n_all and self.true_finite[i]
        return float(self.true_all.max[i]) if ok else 0.0
