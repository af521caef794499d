"""Clocks of the control loop. Time is an integer count of nanoseconds, exact at any rate."""

from __future__ import annotations

import time

#: The last stretch before a deadline is waited by spinning on the clock, not by sleeping (ns):
#: a sleeping thread wakes late by the kernel's timer slack plus the CPU's way out of idle
#: (here, a 2-vCPU VM: 0.09 ms at the median, 0.3-0.5 ms at p99), which an absolute deadline
#: turns into period jitter twice (the late period and the short one after it). Spinning the
#: last 0.2 ms costs about that much of a core per tick of a real-time loop.
SPIN_NS = 200_000


class SimClock:
    """Simulation time: advances one period per tick and never sleeps (deterministic)."""

    wall = False  # ticks are not tied to real time
    consecutive_overruns = 0  # a simulation is never late

    def __init__(self, rate_hz: float) -> None:
        self.period_ns = int(round(1e9 / rate_hz))
        self.tick = 0

    def start(self) -> None:
        """The loop begins now (tick 0)."""
        self.tick = 0

    @property
    def now_ns(self) -> int:
        """Time of the current tick (ns since the start of the run)."""
        return self.tick * self.period_ns

    def wait_next(self) -> None:
        """Move to the next tick without waiting."""
        self.tick += 1


class WallClock(SimClock):
    """Real time with absolute deadlines: tick k is due at start + k * period, never drifting."""

    wall = True

    def __init__(self, rate_hz: float, spin_ns: int = SPIN_NS) -> None:
        super().__init__(rate_hz)
        self.spin_ns = spin_ns  # wait this much before each deadline by spinning
        self.start_ns = time.perf_counter_ns()
        self.overruns = 0  # ticks whose work ran past the next deadline
        self.consecutive_overruns = 0  # ... in a row, up to now

    def start(self) -> None:
        """Tick 0 is due now; every later deadline is counted from here."""
        super().start()
        self.start_ns = time.perf_counter_ns()
        self.overruns = 0
        self.consecutive_overruns = 0

    def wait_next(self) -> None:
        """Wait until the next absolute deadline (a sleep, then a spin for the last `spin_ns`);
        count an overrun when already past it."""
        self.tick += 1
        now = time.perf_counter_ns
        deadline = self.start_ns + self.tick * self.period_ns
        remaining = deadline - now()
        if remaining < 0:
            self.overruns += 1
            self.consecutive_overruns += 1
            return
        self.consecutive_overruns = 0
        if remaining > self.spin_ns:
            time.sleep((remaining - self.spin_ns) / 1e9)
        while now() < deadline:
            pass
