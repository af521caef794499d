"""What a hardware driver is: the interface the hardware backend drives, and its link counters.

A driver plugin registers its config class against a factory `(config, DriverContext)`; the
object it builds has the attributes and methods of `Driver`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Protocol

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


class Driver(Protocol):
    """One robot's connection."""

    port: str  # where the robot is (named in every message)
    q_rad: np.ndarray  # latest joint angles
    dq_rad_s: np.ndarray  # latest joint velocities
    force_n: float  # latest force reading (NaN if the channel is faulty)
    received_ns: int  # perf_counter_ns of the latest good state
    answered: bool  # the latest state reflects the last command (the device acknowledged it)
    fault: str  # non-empty once the link failed: what happened, naming the port
    fault_code: str  # the event code of that failure, e.g. 'link.disconnected'
    stats: LinkStats  # link counters
    scaling: object  # unit conversions (convert.Scaling)

    def open(self) -> None:
        """Connect and check the device; raise BuildError located at the driver's config."""

    def fileno(self) -> int:
        """A file descriptor that becomes readable when data arrives."""

    def poll(self) -> bool:
        """Take in what arrived without blocking; True if a new state arrived."""

    def wait_state(self, timeout_s: float) -> bool:
        """Block until a new state arrives (True) or timeout_s passes (False)."""

    def command(self, tau_nm: np.ndarray) -> np.ndarray:
        """Send joint torques (N*m); return the torques the device was actually given."""

    def close(self) -> None:
        """Motors off, link closed; safe to call twice."""
