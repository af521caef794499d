"""The Backend protocol: what the control loop needs from a simulator or from hardware.

The loop never asks which backend it has. Readings live in preallocated `RobotReading`s that
the backend updates in place; commands are arrays whose meaning is the backend's
`command_kind` (checked against the motion controller when the pipeline is built).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

#: Object actions a backend may support (events require them).
PUSH_OBJECT = "push_object"
WITHDRAW_SUPPORT = "withdraw_support"
SET_OBJECT_STIFFNESS = "set_object_stiffness"
SET_OBJECT_FRICTION = "set_object_friction"
DISPLACE_OBJECT = "displace_object"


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


@dataclass(frozen=True)
class RobotSetup:
    """What a backend needs to know about one robot."""

    name: str  # robot name (topic prefix)
    entry: Any  # the robot's validated RobotEntry config
    path: tuple[str | int, ...]  # config path of the entry, for located errors
    initial_ee_m: np.ndarray | None  # where the end effector should start, if known
    kinematics: Any = None  # robot kinematics (None for a point end effector)


@dataclass(frozen=True)
class BackendSetup:
    """Everything a backend factory receives besides its own config."""

    experiment: Any  # the validated experiment
    robots: list[RobotSetup]  # in loop order
    dt_s: float  # control period
    registries: Any = None  # the plugin registries (hardware drivers are plugins)
    connect: bool = True  # False: validate only, do not open hardware ports


class BuildError(Exception):
    """A config that validates but cannot be built; `path` locates it in the YAML."""

    def __init__(self, path: tuple[str | int, ...], message: str) -> None:
        self.path = path
        self.message = message
        super().__init__(message)


class Backend(Protocol):
    """A simulator or a hardware connection, stepped at the control rate."""

    command_kind: str  # what `command()` takes, e.g. "ee_position" or "joint_torque"
    supports: frozenset[str]  # object actions available to events

    def reset(self) -> None:
        """Put everything at its initial state; readings are valid afterwards."""

    def read(self, index: int) -> RobotReading:
        """The current reading of robot `index` (updated in place at every step)."""

    def command(self, index: int, cmd: np.ndarray) -> None:
        """Set robot `index`'s command for the next step."""

    def step(self) -> None:
        """Advance by one control period and refresh the readings."""

    def object_position(self) -> np.ndarray:
        """The object's true centre in the world frame (m)."""

    def add_object_force(self, force_n: np.ndarray) -> None:
        """Add a constant external force (world frame, N) on the object until removed."""

    def withdraw_support(self) -> None:
        """Remove whatever holds the object besides the grasp."""

    def set_object_stiffness(self, stiffness_n_per_m: float) -> None:
        """Change the object's true contact stiffness."""

    def displace_object(self, offset_m: np.ndarray) -> None:
        """Move the object by offset_m at once (world, m): a contact-loss fault."""

    def close(self) -> None:
        """Release resources; safe to call twice."""
