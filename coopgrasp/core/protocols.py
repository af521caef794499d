"""The Protocol of every component kind, and the capabilities only some backends have.

The registry checks every factory's product against its kind's Protocol when the pipeline is
built (a plugin lacking a member is a located error naming it). What only some backends can do
is a runtime-checkable capability Protocol that events and the loop ask for at build time with
`isinstance`; a third-party backend gains an ability by implementing its capability alone.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from coopgrasp.core.commands import CommandKind
from coopgrasp.core.records import ContactForces, EventRecord, LinkContact, Quiet, RobotReading

# --- component kinds ---------------------------------------------------------------------


@runtime_checkable
class Sensor(Protocol):
    """A force sensor model: the true contact force in, a measured sample out."""

    range_n: float  # the force (N) at which the reading saturates: the supervisor's limit

    def reset(self) -> None:
        """Back to the state before the run."""

    def read(self, t_s: float, true_force_n: float) -> float:
        """The measured force (N) at time t_s for the true compressive force (N)."""


@runtime_checkable
class Controller(Protocol):
    """A force controller: measured force in, the admittance offset X_r (m) out."""

    force_ref_n: float  # F_r now (N)
    last_error_n: float  # E = F_r - F of the last step (N)
    clamped: bool  # the last offset was cut by the controller's own anti-windup

    def reset(self) -> None:
        """Back to the state before the run."""

    def step(self, force_n: float, dt_s: float) -> float:
        """The offset X_r (m, along the approach) after one step with this sample."""


@runtime_checkable
class Motion(Protocol):
    """A motion controller: commanded end-effector position X_c -> a backend command."""

    command_kind: CommandKind  # what its commands mean (must match the backend's)
    q_target: np.ndarray  # the joint target of the last command (rad; empty without joints)
    target_ok: bool  # the last target was reachable (IK converged)

    def reset(self, reading: RobotReading) -> None:
        """Start from the robot's current reading."""

    def command(
        self, t_s: float, x_c: np.ndarray, reading: RobotReading, dt_s: float
    ) -> np.ndarray:
        """The command for X_c (world, m), in `command_kind` units."""


@runtime_checkable
class Trajectory(Protocol):
    """A desired end-effector path X_d(t) (world, m)."""

    def bind_start(self, start_m: np.ndarray) -> None:
        """Learn where the robot really starts (for paths relative to the start)."""

    def initial_position(self) -> np.ndarray | None:
        """Where the path begins, if it says so without a start (m)."""

    def position(self, t_s: float, out: np.ndarray) -> np.ndarray:
        """Write X_d(t_s) into `out` (world, m) and return it."""


@runtime_checkable
class Event(Protocol):
    """Something that happens to the world at a time or once a condition holds."""

    requires: type | None  # the backend capability it acts through (checked at build)

    def update(self, t_s: float, forces_n: np.ndarray, world: Any) -> list[EventRecord]:
        """Act if triggered; return what happened."""


@runtime_checkable
class Foreseeable(Protocol):
    """An event that can say when it will next be able to act (every built-in can): the loop
    runs the ticks before that in one compiled call where it can."""

    def quiet(self) -> list[Quiet] | None:
        """The conditions under which update() does nothing, as of its last update (all must
        hold); None when it cannot say."""


@runtime_checkable
class Backend(Protocol):
    """A simulator or a hardware connection, stepped at the control rate.

    Readings live in preallocated `RobotReading`s that the backend updates in place."""

    command_kind: CommandKind  # what `command()` takes

    def reset(self) -> None:
        """Put everything at its initial state; readings are valid afterwards."""

    def read(self, index: int) -> RobotReading:
        """The current reading of robot `index` (updated in place at every step)."""

    def command(self, index: int, cmd: np.ndarray) -> None:
        """Set robot `index`'s command for the next step."""

    def step(self) -> None:
        """Advance by one control period and refresh the readings."""

    def object_position(self) -> np.ndarray:
        """The object's true centre in the world frame (m); NaN where it is not known."""

    def close(self) -> None:
        """Release resources; safe to call twice."""


@runtime_checkable
class Driver(Protocol):
    """One robot's hardware connection (hardware backend)."""

    port: str  # where the robot is (named in every message)
    q_rad: np.ndarray  # latest joint angles
    dq_rad_s: np.ndarray  # latest joint velocities
    force_n: float  # latest force reading (NaN if the channel is faulty)
    received_ns: int  # perf_counter_ns of the latest good state
    answered: bool  # the latest state reflects the last command (the device acknowledged it)
    acked: int  # the sequence number of the last command the device says it applied
    command_held_s: float  # by the device's own clock, how long it applied the command before
    # the last one it acknowledged (s; NaN until two commands are acknowledged)
    fault: str  # non-empty once the link failed: what happened, naming the port
    fault_code: str  # the event code of that failure, e.g. 'link.disconnected'
    enabled: bool  # the host enabled the motors (and has not disabled them since)
    stats: Any  # link counters (backends.hardware.driver.LinkStats)
    scaling: Any  # unit conversions (backends.hardware.convert.Scaling)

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

    def disable(self) -> None:
        """Send motors-off now, without waiting (also after a link fault); safe to call twice."""

    def motors_off(self) -> bool:
        """Non-blocking: True once the device has confirmed the last `disable` (or the motors
        were never enabled)."""

    def close(self) -> None:
        """Motors off, port closed; safe to call twice."""


# --- backend capabilities ----------------------------------------------------------------


@runtime_checkable
class Simulated(Protocol):
    """Time is simulated: the loop runs as fast as it can and the world's truth is known."""

    def simulated_time_s(self) -> float:
        """Simulated time since reset (s)."""


@runtime_checkable
class PushesObject(Protocol):
    """Can push the object with an external force."""

    def add_object_force(self, force_n: np.ndarray) -> None:
        """Add a constant external force (world frame, N) on the object until removed."""


@runtime_checkable
class WithdrawsSupport(Protocol):
    """Can take away what holds the object besides the grasp."""

    def withdraw_support(self) -> None:
        """Remove whatever holds the object besides the grasp."""


@runtime_checkable
class ChangesObjectStiffness(Protocol):
    """Can change the object's true contact stiffness."""

    def set_object_stiffness(self, stiffness_n_per_m: float) -> None:
        """Change the object's true contact stiffness (N/m)."""


@runtime_checkable
class ChangesObjectFriction(Protocol):
    """Can change the object's friction coefficient."""

    def set_object_friction(self, friction: float) -> None:
        """Change the object's friction coefficient (dimensionless)."""


@runtime_checkable
class DisplacesObject(Protocol):
    """Can move the object at once (a contact-loss fault)."""

    def displace_object(self, offset_m: np.ndarray) -> None:
        """Move the object by offset_m at once (world, m)."""


@runtime_checkable
class ReportsObjectPose(Protocol):
    """Knows the object's full pose."""

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The object's centre (world, m) and orientation (unit quaternion x, y, z, w)."""


@runtime_checkable
class ReportsTrueContacts(Protocol):
    """Knows the true contact force at each robot's tool, normal and tangential."""

    def true_contact(self, index: int) -> ContactForces:
        """The true contact of robot `index`'s tool with the object (N)."""


@runtime_checkable
class ReportsLinkContacts(Protocol):
    """Knows which links of each robot touch the object."""

    def link_contacts(self, index: int) -> list[LinkContact]:
        """Contacts of robot `index`'s links other than its sensing tool with the object."""


@runtime_checkable
class ReportsRobotContacts(Protocol):
    """Knows which links of two robots touch each other."""

    def robot_contacts(self) -> list[tuple[int, str, int, str, float]]:
        """Contacts between robots now: (robot a, link of a, robot b, link of b, normal N)."""


@runtime_checkable
class ReportsSelfContacts(Protocol):
    """Knows which links of one robot touch each other (beyond those touching at home)."""

    def self_contacts(self, index: int) -> list[tuple[str, str, float]]:
        """Robot `index`'s colliding link pairs now: (link, link, penetration m)."""


@runtime_checkable
class OwnForceSensors(Protocol):
    """The robots measure their contact force themselves (hardware): the sensor models step
    aside and the reading's `force_n` is used."""

    def sensor_range_n(self, index: int) -> float:
        """The force (N) robot `index`'s own sensor chain saturates at."""


@runtime_checkable
class LinkDiagnostics(Protocol):
    """Has communication links that report errors and counters (hardware)."""

    def drain_link_events(self) -> list[EventRecord]:
        """The link events since the last call (the list is emptied)."""

    def link_stats(self) -> list[dict[str, int | str]]:
        """Per robot: its port and link counters."""


@runtime_checkable
class DeviceClocks(Protocol):
    """Devices that time-stamp their states with their own clocks (hardware): how late the
    loop's commands were is measured where it matters, on the device."""

    def late_commands(self) -> int:
        """Commands in a row, up to now, that some device applied for longer than 1.5 periods
        by its own clock (the loop's next command came late); 0 after one that was on time."""


@runtime_checkable
class DisablesMotors(Protocol):
    """Real motors (hardware): a stop turns them off and waits for the devices to confirm, before
    the log is finalised (pipeline/runner.py)."""

    def disable_motors(self, timeout_s: float) -> list[EventRecord]:
        """Every motor off, waiting up to `timeout_s` (wall s) for confirmations; one event per
        robot that was enabled: `motors.off`, or `motors.unconfirmed` (an error) on timeout."""


@runtime_checkable
class ProvidesAttachments(Protocol):
    """Made files the log should embed (e.g. the simulator scene it generated)."""

    attachments: dict[str, bytes]  # file name -> content, added to the log's attachments


@runtime_checkable
class StepsNatively(Protocol):
    """A simulator the native path can step itself, ticks at a time (native/span.py), with
    the robots' compiled ticks between its steps."""

    def native_stepper(self) -> Any:
        """What the compiled span binds (a native.span.MujocoStepper or IdealStepper), or
        None when this backend's step is not native in this run."""

    def stepped_natively(self, ticks: int, force_true_n: list[float], failure: str) -> None:
        """The compiled span stepped `ticks` ticks and left each robot's true force (N): bring
        the backend's own state up to date; raise as `step` would have if the physics failed
        (failure: the simulator's error message that ended the span, or '')."""


#: every capability, by the name errors and `coopgrasp plugins` use
CAPABILITIES: dict[str, type] = {
    "simulated": Simulated,
    "push_object": PushesObject,
    "withdraw_support": WithdrawsSupport,
    "set_object_stiffness": ChangesObjectStiffness,
    "set_object_friction": ChangesObjectFriction,
    "displace_object": DisplacesObject,
    "object_pose": ReportsObjectPose,
    "true_contacts": ReportsTrueContacts,
    "link_contacts": ReportsLinkContacts,
    "robot_contacts": ReportsRobotContacts,
    "self_contacts": ReportsSelfContacts,
    "own_force_sensors": OwnForceSensors,
    "link_diagnostics": LinkDiagnostics,
    "device_clocks": DeviceClocks,
    "disables_motors": DisablesMotors,
    "attachments": ProvidesAttachments,
    "steps_natively": StepsNatively,
}

_PROTOCOL_BASE_ATTRS = frozenset(dir(Protocol)) | {
    "__annotations__",
    "__dict__",
    "__weakref__",
    "__parameters__",
    "__protocol_attrs__",
    "__non_callable_proto_members__",
    "_is_protocol",
    "_is_runtime_protocol",
    "__abstractmethods__",
    "_abc_impl",
    "__orig_bases__",
}


def protocol_members(proto: type) -> list[str]:
    """The attribute and method names a Protocol requires, in declaration order."""
    names: list[str] = []
    for base in reversed(proto.__mro__):
        if base in (object, Protocol) or not getattr(base, "_is_protocol", False):
            continue
        for name in [*base.__dict__.get("__annotations__", {}), *base.__dict__]:
            if name.startswith("__") or name in _PROTOCOL_BASE_ATTRS or name in names:
                continue
            names.append(name)
    return names


def missing_members(obj: object, proto: type) -> list[str]:
    """The members of `proto` that `obj` lacks (empty: it satisfies the Protocol)."""
    return [name for name in protocol_members(proto) if not hasattr(obj, name)]


def capabilities_of(backend: object) -> list[str]:
    """The names of the capabilities a backend has."""
    return [name for name, proto in CAPABILITIES.items() if isinstance(backend, proto)]
