"""What a hardware driver is: the interface the hardware backend drives, and its link counters.

A driver plugin registers its config class against a factory `(config, DriverContext)`; the
object it builds has the attributes and methods of `coopgrasp.core.protocols.Driver`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class DriverContext:
    """What a driver factory gets besides its config."""

    robot: str  # robot name
    path: tuple[str | int, ...]  # config path of the driver, for located errors
    n_joints: int  # actuated joints, in the spec's order
    home_rad: np.ndarray  # the spec's home pose of the actuated joints (rad)
    effort_nm: np.ndarray  # URDF torque limits of the actuated joints (N*m)
    dt_s: float  # control period


@dataclass
class LinkStats:
    """Counters of one link, reported in the run summary and the log's metadata."""

    states: int = 0  # good STATE frames used
    commands: int = 0  # COMMAND frames sent
    crc_errors: int = 0  # frames dropped for a bad CRC
    rejected: int = 0  # well-formed frames dropped for impossible content
    sequence_gaps: int = 0  # frames missing, by the device's sequence numbers
    garbage_bytes: int = 0  # bytes skipped between frames
    device_faults: int = 0  # FAULT frames from the device
    bytes_in: int = 0  # bytes read
    short_writes: int = 0  # frames the port could not take whole (its buffer was full)

    def as_dict(self) -> dict[str, int]:
        """The counters by name."""
        return asdict(self)

    @property
    def errors(self) -> int:
        """Everything that went wrong on the wire."""
        return self.crc_errors + self.rejected + self.sequence_gaps + self.device_faults
