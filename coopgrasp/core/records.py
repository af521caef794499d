"""Records that cross layers: what happened (EventRecord) and what a robot reads (RobotReading)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True)
class EventRecord:
    """One thing that happened, for the log and the summary."""

    t_s: float  # simulation time
    name: str  # event code, e.g. 'push_object.start'
    level: int  # 0 OK, 1 WARN, 2 ERROR (diagnostic_msgs levels)
    values: dict[str, str] = field(default_factory=dict)  # what exactly happened


@dataclass
class RobotReading:
    """One robot's state at the current tick, updated in place by the backend."""

    q_rad: np.ndarray  # actuated joint positions
    dq_rad_s: np.ndarray  # actuated joint velocities
    tau_nm: np.ndarray  # applied actuated joint torques
    ee_position_m: np.ndarray = field(default_factory=lambda: np.zeros(3))  # fingertip, world
    force_true_n: float = 0.0  # true compressive contact force along the sensor axis
    force_n: float = math.nan  # the robot's own force reading (hardware; NaN in simulation)
    age_s: float = 0.0  # how old this reading is (0: fresh this tick)
    fault: str = ""  # a link failure, naming the port (hardware); empty while healthy
    fault_code: str = ""  # its event code, e.g. 'link.disconnected'

    @classmethod
    def empty(cls, n_joints: int) -> RobotReading:
        """A zeroed reading for a robot with `n_joints` actuated joints."""
        return cls(np.zeros(n_joints), np.zeros(n_joints), np.zeros(n_joints))


class ContactForces(NamedTuple):
    """The true contact between one robot's tool and the object (simulation only).

    normal_n is compressive (>= 0); tangential_n is the friction force's magnitude; both N.
    (A named tuple: backends make one per robot and tick, a third of a frozen dataclass's cost.)
    """

    normal_n: float
    tangential_n: float

    @property
    def cone_ratio(self) -> float:
        """|f_t| / f_n: the friction the contact uses (compare with mu); NaN without contact."""
        return self.tangential_n / self.normal_n if self.normal_n > 0.0 else math.nan


@dataclass(frozen=True)
class LinkContact:
    """A contact between a robot link (not its sensing tool) and the object."""

    link: str  # the link's name in the robot's URDF
    normal_n: float  # compressive force (N)


class Quiet(NamedTuple):
    """A condition under which a declared event does nothing at the ticks to come (its
    `update` returns nothing and changes nothing): while t_s - start_s < after_s (s), and,
    where above_n is a number, while "every measured force > above_n (N)" stays `above`.
    The loop runs such ticks in one compiled call (native/span.py)."""

    start_s: float = 0.0
    after_s: float = math.inf
    above_n: float = math.nan  # NaN: no condition on the forces
    above: bool = False
