"""Sensor faults injected between a robot's sensor and the supervisor (fault-injection events)."""

from __future__ import annotations

import math


class SensorFaults:
    """One robot's sensor line: passes samples through, or corrupts them while a fault lasts.

    `apply` returns (force in N, age in s of the sample); a dropout repeats the last fresh sample
    with a growing age, a stuck sensor repeats one value that looks fresh.
    """

    def __init__(self, range_n: float) -> None:
        self.range_n = range_n
        self.mode: str | None = None
        self.until = math.inf
        self.magnitude = 0.0
        self.stuck = 0.0
        self.last = 0.0
        self.last_t = 0.0

    def start(self, mode: str, t_s: float, duration_s: float, magnitude_n: float) -> None:
        """Begin a fault at t for duration_s."""
        self.mode, self.until, self.magnitude, self.stuck = (
            mode,
            t_s + duration_s,
            magnitude_n,
            self.last,
        )

    def apply(self, t_s: float, force_n: float) -> tuple[float, float]:
        """The sample the supervisor sees, and its age (s)."""
        if self.mode is not None and t_s >= self.until - 1e-12:
            self.mode = None
        mode = self.mode
        if mode is None:
            self.last, self.last_t = force_n, t_s
            return force_n, 0.0
        if mode == "nan":
            return math.nan, 0.0
        if mode == "stuck":
            return self.stuck, 0.0
        if mode == "dropout":
            return self.last, t_s - self.last_t
        if mode == "saturation":
            return self.magnitude or self.range_n, 0.0
        return force_n + self.magnitude, 0.0  # spike
