"""The ideal force sensor: the true normal contact force, unchanged."""

from __future__ import annotations

import math

from coopgrasp.config.components import IdealSensorConfig


class IdealSensor:
    """Measured force = true force (N)."""

    def __init__(self, config: IdealSensorConfig, ctx: object = None) -> None:
        self.config = config
        self.range_n = math.inf  # it never saturates

    def reset(self) -> None:
        """No state."""

    def read(self, t_s: float, true_force_n: float) -> float:
        """The measured force (N) at time t for a true compressive force (N)."""
        return true_force_n
