"""Clocks of the control loop. Time is an integer count of nanoseconds, exact at any rate."""

from __future__ import annotations

import time
from collections.abc import Callable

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
    """Real time with absolute deadlines: tick slot k is due at start + k * period, never
    drifting; a period whose tick cannot start in time is skipped, never made up.

    The policy is ros2_control's controller manager's (ros2_control_node: after an update that
    ran past the next period it moves the next wake-up forward by whole periods and warns
    "Overrun detected", instead of running the missed updates back to back). Here a tick may
    start up to `grace_ns` (half a period) after its deadline; a loop that cannot start it by
    then (its work ran long, or the process woke late or got no CPU) skips that period and
    waits for the next deadline; after a tick whose work ran past the next deadline it also
    rests half a period (that tick's own command went out late). So ticks start at least half
    a period apart, and a device never gets a burst of commands after a stall. `now_ns` stays
    the time of the tick's own period, so a skipped period is a gap in the run's time stamps.
    Skipped periods are counted here (`skipped`, `skipped_last`) and in the log's
    `/loop/timing` (`skipped_periods`)."""

    wall = True

    def __init__(
        self,
        rate_hz: float,
        spin_ns: int = SPIN_NS,
        time_ns: Callable[[], int] = time.perf_counter_ns,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        super().__init__(rate_hz)
        self.spin_ns = spin_ns  # wait this much before each deadline by spinning
        self.grace_ns = self.period_ns // 2  # how late a tick may start before it is skipped
        self._time_ns, self._sleep = time_ns, sleep  # a monotonic ns clock; sleep(s)
        self.start_ns = time_ns()
        self.skipped = 0  # periods skipped over the run
        self.skipped_last = 0  # ... just before the current tick
        self.overruns = 0  # waits that had to skip one or more periods
        self.consecutive_overruns = 0  # periods skipped since the last tick that kept its own

    def start(self) -> None:
        """Tick 0 is due now; every later deadline is counted from here."""
        super().start()
        self.start_ns = self._time_ns()
        self.skipped = self.skipped_last = self.overruns = self.consecutive_overruns = 0

    def wait_next(self) -> None:
        """Wait for the next period's deadline (a sleep, then a spin for the last `spin_ns`);
        skip every period whose tick can no longer start within `grace_ns` of its deadline."""
        self.tick += 1
        now, period, grace = self._time_ns, self.period_ns, self.grace_ns
        deadline = self.start_ns + self.tick * period
        ended = now()
        # after a tick that ran past the next deadline (its command went out late) the loop
        # rests half a period: the device never gets two commands within half a period
        rest_until = ended + grace if ended > deadline else 0
        skipped = 0
        while True:
            t = now()
            late = max(t, rest_until) - deadline
            if late >= grace:  # this period's start window has closed: on to the next one
                n = (late - grace) // period + 1
                skipped += n
                self.tick += n
                deadline += n * period
                continue
            target = max(deadline, rest_until)
            if t >= target:
                break
            if target - t > self.spin_ns:
                self._sleep((target - t - self.spin_ns) / 1e9)
            while now() < target:
                pass
            # a sleep or a spin that ended too late (the process got no CPU) goes round again
        self.skipped_last = skipped
        if skipped:
            self.skipped += skipped
            self.overruns += 1
            self.consecutive_overruns += skipped
        else:
            self.consecutive_overruns = 0
