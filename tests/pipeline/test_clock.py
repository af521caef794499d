"""Clocks: the simulation clock never waits; the wall clock keeps absolute deadlines."""

from __future__ import annotations

import time

import numpy as np
import pytest

from coopgrasp.core.timing import loop_timing
from coopgrasp.pipeline.clock import SimClock, WallClock


def test_sim_clock_counts_exact_nanoseconds_and_never_overruns() -> None:
    c = SimClock(3000.0)  # a period that is not a whole number of microseconds
    c.start()
    for _ in range(3000):
        c.wait_next()
    assert c.now_ns == 3000 * 333_333 and c.consecutive_overruns == 0 and not c.wall


@pytest.mark.wallclock
def test_wall_clock_deadlines_are_absolute_and_late_ticks_are_counted() -> None:
    c = WallClock(200.0)  # 5 ms
    c.start()
    starts = []
    for k in range(12):
        starts.append(time.perf_counter_ns() - c.start_ns)
        if k in (3, 4, 5):
            time.sleep(0.012)  # work longer than two periods, three ticks running
        c.wait_next()
    # ticks 3, 4, 5 and the catch-up ticks after them ran past their next deadline
    assert c.overruns >= 3
    # no drift: once caught up, tick k starts at (not before) k periods
    assert all(s >= k * c.period_ns for k, s in enumerate(starts))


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
