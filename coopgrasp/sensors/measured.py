"""The force a real robot measured itself: on hardware it replaces the simulated sensor model."""

from __future__ import annotations

from coopgrasp.core.records import RobotReading


class MeasuredForce:
    """Reads the backend's calibrated force (N); the true force is unknown on hardware."""

    def __init__(self, reading: RobotReading, range_n: float) -> None:
        self.reading = reading  # updated in place by the backend every tick
        self.range_n = range_n  # where the robot's own sensor chain saturates (N)

    def reset(self) -> None:
        """No state."""

    def read(self, t_s: float, true_force_n: float) -> float:
        """The robot's own reading (N); `true_force_n` is ignored (it is not known)."""
        return self.reading.force_n
