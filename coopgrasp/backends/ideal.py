"""The paper's own model (its sections 2.3-2.4): the fast reference backend.

- Each end effector follows its commanded position through a first-order lag (0 = perfect).
- The object is a rigid body that translates, with its mass, on a frictionless support, in the
  span of the robots' approach directions: along the grasp axis for two opposing fingers, in
  their plane for three fingers at 120 degrees, in 3-D for any other set. It does not rotate.
- Each contact is the linear spring of eq. 4, F = K_o * depth (plus optional damping), with the
  object's true stiffness and true position: depth = half-width - (o - x) . a.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from coopgrasp.config.components import IdealBackendConfig
from coopgrasp.core.commands import CommandKind
from coopgrasp.core.errors import BuildError
from coopgrasp.core.records import ContactForces, RobotReading
from coopgrasp.core.setup import BackendSetup
from coopgrasp.native.span import IdealStepper

#: the object's orientation, which never changes here (read-only, so it is shared safely)
_IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])
_IDENTITY.flags.writeable = False


def contact_force_n(
    depth_m: float, depth_rate_m_s: float, stiffness_n_per_m: float, damping_n_s_per_m: float
) -> float:
    """Eq. 4 with damping: compressive force (N) of a contact `depth_m` deep, never pulling."""
    if depth_m <= 0.0:
        return 0.0
    return max(0.0, stiffness_n_per_m * depth_m + damping_n_s_per_m * depth_rate_m_s)


def motion_basis(approach: np.ndarray) -> np.ndarray:
    """Orthonormal rows spanning the approach directions (p x 3, unit rows), first row the first
    approach: the directions the contact forces can move the object in."""
    rows = [approach[0] / np.linalg.norm(approach[0])]
    for a in approach[1:]:
        rest = a - sum((a @ b) * b for b in rows)
        norm = float(np.linalg.norm(rest))
        if norm > 1e-9:
            rows.append(rest / norm)
    return np.array(rows)


class IdealBackend:
    """Point end effectors pinching a rigid object through linear contact springs."""

    command_kind = CommandKind.EE_POSITION

    def __init__(self, config: IdealBackendConfig, setup: BackendSetup) -> None:
        self.config = config
        self.dt_s = setup.dt_s
        obj = setup.experiment.object
        self.mass_kg = obj.mass_kg
        self.damping = obj.damping_n_s_per_m
        self.initial_stiffness = obj.stiffness_n_per_m
        self.initial_object = np.asarray(obj.position_m, float)
        n = len(setup.robots)
        self.approach = np.array([r.entry.approach_axis for r in setup.robots], float)
        # an orthonormal basis of the directions the object can move in (rows, world); its
        # first row is the first robot's approach, so two opposing fingers give the grasp axis
        self.basis = motion_basis(self.approach)
        # proj[i][k]: how much robot i's contact force pushes along basis row k
        self.proj = [[float(a @ b) for b in self.basis] for a in self.approach]
        self.half_width = np.array([obj.half_extent_along(tuple(a)) for a in self.approach])
        starts = []
        for r in setup.robots:
            if r.initial_ee_m is None:
                raise BuildError(
                    (*r.path, "start_position_m"),
                    "the ideal backend needs a start: give start_position_m, or a trajectory "
                    "whose first waypoint has position_m",
                )
            starts.append(r.initial_ee_m)
        self.initial_ee = np.array(starts, float)
        # 1 - exp(-dt/lag): exact discretisation of the first-order lag (1 = perfect motion).
        self.blend = 1.0 if config.lag_s <= 0.0 else 1.0 - math.exp(-self.dt_s / config.lag_s)
        self.readings = [RobotReading.empty(0) for _ in range(n)]
        nb = len(self.basis)
        self._native = _native_state(self, n, nb) if setup.native else None
        if self._native is None:  # the Python step's own arrays
            self.ee, self.cmd, self.depth = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)
            self.obj, self.external = np.zeros(3), np.zeros(3)
            self.obj_s, self.obj_v = np.zeros(nb), np.zeros(nb)  # basis coordinates (m, m/s)
            self._scalars = np.zeros(2)  # stiffness, present
        self.reset()

    # the contact stiffness and the object's presence, in one array (the native step's
    # structure when it runs)
    stiffness = property(
        lambda self: float(self._scalars[0]),
        lambda self, v: self._scalars.__setitem__(0, v),
        doc="the true contact stiffness K_o (N/m)",
    )
    present = property(
        lambda self: bool(self._scalars[1]),
        lambda self, v: self._scalars.__setitem__(1, float(v)),
        doc="False once a contact-loss fault took the object out of the grasp",
    )

    def reset(self) -> None:
        """Robots at their starts, object at its true position and at rest."""
        self.ee[:] = self.initial_ee
        self.cmd[:] = self.initial_ee
        self.obj[:] = self.initial_object
        self.obj_s[:] = 0.0  # displacement, in basis coordinates (m)
        self.obj_v[:] = 0.0  # velocity, in basis coordinates (m/s)
        self.ticks = 0
        self.stiffness = self.initial_stiffness
        self.external[:] = 0.0
        self.present = True
        self.depth[:] = self._depths()
        self._refresh(np.zeros(len(self.readings)))

    def _depths(self) -> np.ndarray:
        if not self.present:
            return np.full(len(self.readings), -1.0)
        centre = self.initial_object + self.basis.T @ self.obj_s
        return self.half_width - np.einsum("ij,ij->i", centre - self.ee, self.approach)

    def _refresh(self, depth_rate: np.ndarray) -> None:
        for i, r in enumerate(self.readings):
            r.ee_position_m[:] = self.ee[i]
            r.force_true_n = contact_force_n(
                self.depth[i], depth_rate[i], self.stiffness, self.damping
            )

    def read(self, index: int) -> RobotReading:
        """The reading of robot `index`."""
        return self.readings[index]

    def command(self, index: int, cmd: np.ndarray) -> None:
        """Target end-effector position (world, m)."""
        self.cmd[index] = cmd

    def step(self) -> None:
        """Move the end effectors, integrate the object (semi-implicit Euler), refresh forces.

        In C when the native path is built (the same arithmetic as `python_step`)."""
        if self._native is not None:
            self._native_step(self._native, self._readings)
            self.ticks += 1
        else:
            self.python_step()

    def python_step(self) -> None:
        """`step` in Python: the reference of the native step."""
        dt = self.dt_s
        self.ee += self.blend * (self.cmd - self.ee)
        depth_prev = self.depth.copy()
        self.depth[:] = self._depths()
        rate = (self.depth - depth_prev) / dt
        self._refresh(rate)
        if not self.config.object_fixed:
            for k, b in enumerate(self.basis):
                push = sum(r.force_true_n * self.proj[i][k] for i, r in enumerate(self.readings))
                accel = (push + self.external @ b) / self.mass_kg
                self.obj_v[k] += accel * dt
                self.obj_s[k] += self.obj_v[k] * dt
        if self.present:
            self.obj[:] = self.initial_object + self.basis.T @ self.obj_s
        self.ticks += 1

    def object_position(self) -> np.ndarray:
        """True object centre (world, m)."""
        return self.obj

    def simulated_time_s(self) -> float:
        """Simulated time since reset (s)."""
        return self.ticks * self.dt_s

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The object's centre (world, m) and orientation (it never rotates: identity)."""
        return self.obj.copy(), _IDENTITY

    def true_contact(self, index: int) -> ContactForces:
        """Robot `index`'s contact: the spring's force, no friction in this model (N)."""
        return ContactForces(self.readings[index].force_true_n, 0.0)

    def add_object_force(self, force_n: np.ndarray) -> None:
        """Add an external force (world, N); only its component in the object's directions of
        motion acts."""
        self.external += np.asarray(force_n, float)

    def withdraw_support(self) -> None:
        """The ideal object has no gravity along the grasp axis: nothing to withdraw."""

    def set_object_stiffness(self, stiffness_n_per_m: float) -> None:
        """Change the true contact stiffness K_o (N/m)."""
        self.stiffness = float(stiffness_n_per_m)

    def displace_object(self, offset_m: np.ndarray) -> None:
        """Move the object: within its directions of motion it slides; across them, far enough,
        it leaves the grasp."""
        offset = np.asarray(offset_m, float)
        along = self.basis @ offset
        self.obj_s += along
        across = offset - self.basis.T @ along
        if np.linalg.norm(across) > float(np.min(self.half_width)):
            self.present = False
        self.obj[:] = self.initial_object + self.basis.T @ self.obj_s + across * (not self.present)

    def native_stepper(self) -> IdealStepper | None:
        """The native step's structure for a compiled span (StepsNatively); None when the
        step runs in Python."""
        return None if self._native is None else IdealStepper(self._native)

    def stepped_natively(self, ticks: int, force_true_n: list[float], failure: str) -> None:
        """A compiled span stepped `ticks` ticks: the tick count and the readings' forces
        (the spring model cannot fail)."""
        self.ticks += ticks
        for r, f in zip(self.readings, force_true_n, strict=True):
            r.force_true_n = f

    def close(self) -> None:
        """Nothing to release."""


def _native_state(backend: IdealBackend, n: int, nb: int) -> Any:
    """Put the backend's state arrays in the native step's structure (None: no native path)."""
    from coopgrasp import native

    if not native.available() or n > native.core().layout()["MAXA"] or nb > 3:
        return None
    from coopgrasp.native.tree import Struct

    st = Struct("ideal")
    backend.ee = st["ee"][: 3 * n].reshape(n, 3)
    backend.cmd = st["cmd"][: 3 * n].reshape(n, 3)
    backend.depth = st["depth"][:n]
    backend.obj, backend.external = st["obj"], st["external"]
    backend.obj_s, backend.obj_v = st["obj_s"][:nb], st["obj_v"][:nb]
    first = st.fields["stiffness"][0]  # stiffness and present: adjacent fields
    assert st.fields["present"][0] == first + 1
    backend._scalars = st.doubles[first : first + 2]
    st["n"], st["nb"], st["dt"], st["blend"] = n, nb, backend.dt_s, backend.blend
    st["mass"], st["damping"] = backend.mass_kg, backend.damping
    st["object_fixed"] = float(backend.config.object_fixed)
    st["basis"], st["initial_object"] = backend.basis, backend.initial_object
    st["approach"], st["half_width"] = backend.approach, backend.half_width
    proj = np.zeros((n, 3))
    proj[:, :nb] = backend.proj
    st["proj"] = proj
    core = native.core()
    for i, r in enumerate(backend.readings):
        core.ideal_bind(st.buf, i, r.ee_position_m)
    backend._readings = tuple(backend.readings)
    backend._native_step = core.ideal_step
    return st.buf
