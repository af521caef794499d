"""Clocks: the simulation clock never waits; the wall clock keeps absolute deadlines."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopgrasp.core.timing import loop_timing
from coopgrasp.pipeline.clock import SimClock, WallClock


def test_sim_clock_counts_exact_nanoseconds_and_never_overruns() -> None:
    c = SimClock(3000.0)  # a period that is not a whole number of microseconds
    c.start()
    for _ in range(3000):
        c.wait_next()
    assert c.now_ns == 3000 * 333_333 and c.consecutive_overruns == 0 and not c.wall


class _FakeTime:
    """A monotonic ns clock that moves only when read (1 us a read: a spin ends), slept on,
    or worked through: the wall clock's policy without the machine's noise."""

    def __init__(self) -> None:
        self.ns = 10**12

    def now(self) -> int:
        self.ns += 1_000
        return self.ns

    def sleep(self, s: float) -> None:
        self.ns += int(s * 1e9)


@given(
    work_ms=st.lists(st.floats(0.0, 25.0), min_size=2, max_size=60),
    oversleep_ms=st.lists(st.floats(0.0, 12.0), min_size=0, max_size=60),
)
@settings(max_examples=300, deadline=None)
def test_wall_clock_skips_missed_periods_and_never_bursts(work_ms, oversleep_ms) -> None:
    """Whatever the work of each tick and however late each sleep ends: every tick starts in
    its own period's window [deadline, deadline + half a period), ticks start at least half a
    period apart, every period is either ticked or skipped (counted), and no period whose
    window was still open is skipped."""
    fake = _FakeTime()
    late = iter(oversleep_ms)

    def sleep(s: float) -> None:  # the kernel wakes the loop late by the next oversleep
        fake.sleep(s + next(late, 0.0) * 1e-3)

    c = WallClock(200.0, time_ns=fake.now, sleep=sleep)  # 5 ms periods
    c.start()
    period, grace = c.period_ns, c.grace_ns
    starts, slots, ends, skipped = [], [], [], 0
    for w in work_ms:
        starts.append(fake.ns - c.start_ns)
        slots.append(c.tick)
        assert c.now_ns == c.tick * period  # the tick's time is its own period's
        fake.ns += int(w * 1e6)  # the tick's work
        end = fake.ns - c.start_ns
        ends.append(end)
        c.wait_next()
        skipped += c.skipped_last
        # a period is skipped only once its window has closed by the time the loop looked
        first_open = -(-(end - grace + 1) // period)  # the first slot whose window is open
        assert c.tick >= max(slots[-1] + 1, first_open)
        if c.skipped_last:
            assert c.consecutive_overruns >= c.skipped_last
    for s, k in zip(starts, slots, strict=True):
        assert k * period <= s < k * period + grace + 2_000  # (+ the reads of the fake clock)
    assert all(b - a >= period - grace for a, b in zip(starts, starts[1:], strict=False))
    # after an overrun (its command went out late) the next tick waits half a period
    for k, (end, s) in enumerate(zip(ends, starts[1:], strict=False)):
        if end > (slots[k] + 1) * period:
            assert s - end >= grace
    assert c.tick == len(work_ms) + c.skipped and c.skipped == skipped


def test_wall_clock_without_late_work_skips_nothing() -> None:
    fake = _FakeTime()
    c = WallClock(1000.0, time_ns=fake.now, sleep=fake.sleep)
    c.start()
    for _ in range(1000):
        fake.ns += 300_000  # 0.3 ms of work in a 1 ms period
        c.wait_next()
    assert c.tick == 1000 and c.skipped == 0 and c.overruns == 0


@pytest.mark.wallclock
def test_wall_clock_on_the_machine_skips_a_late_tick_instead_of_bursting() -> None:
    c = WallClock(200.0)  # 5 ms
    c.start()
    starts, slots = [], []
    for k in range(12):
        starts.append(time.perf_counter_ns() - c.start_ns)
        slots.append(c.tick)
        if k == 3:
            time.sleep(0.012)  # work longer than two periods
        c.wait_next()
    assert c.skipped >= 1 and c.overruns >= 1
    assert slots[4] - slots[3] >= 2  # the periods whose windows closed were skipped
    # no drift and no catching up: every tick starts at (not before) its own period
    assert all(s >= k * c.period_ns for k, s in zip(slots, starts, strict=True))


def test_loop_timing_statistics_of_known_ticks() -> None:
    period = 2_000_000
    wall = np.arange(100, dtype=np.int64) * period
    wall[50] += 500_000  # one tick started 0.5 ms late
    busy = np.full(100, 1_000_000, np.int64)
    busy[20:23] = 2_500_000  # three ticks ran 0.5 ms past the next deadline
    t = loop_timing(wall, busy, 500.0)
    assert t.achieved_hz == 500.0
    assert t.period_p50_ms == 2.0 and t.period_max_ms == 2.5
    assert t.jitter_max_ms == 0.5
    assert t.overruns == 3 and t.max_consecutive_overruns == 3
    assert loop_timing(wall[:1], busy[:1], 500.0) is None


def test_loop_timing_counts_skipped_periods_apart_from_jitter() -> None:
    period = 1_000_000
    due = np.arange(100, dtype=np.int64) * period
    due[60:] += 2 * period  # two periods skipped before tick 60
    wall = due.copy()
    wall[30] += 200_000  # one tick started 0.2 ms late
    busy = np.full(100, 300_000, np.int64)
    t = loop_timing(wall, busy, 1000.0, due)
    assert t.skipped_periods == 2 and t.skipped_pct == pytest.approx(100 * 2 / 101)
    assert t.jitter_max_ms == pytest.approx(0.2)  # the skipped gap is not jitter
    assert t.period_max_ms == pytest.approx(3.0)
    assert t.overruns == 0
