"""The paper's own model (its sections 2.3-2.4): the fast reference backend.

- Each end effector follows its commanded position through a first-order lag (0 = perfect).
- The object is a rigid body that moves only along the grasp axis (the first robot's approach
  direction), with its mass, on a frictionless support.
- Each contact is the linear spring of eq. 4, F = K_o * depth (plus optional damping), with the
  object's true stiffness and true position: depth = half-width - (o - x) . a.
"""

from __future__ import annotations

import math

import numpy as np

from coopgrasp.backends.base import (
    DISPLACE_OBJECT,
    PUSH_OBJECT,
    SET_OBJECT_STIFFNESS,
    WITHDRAW_SUPPORT,
    BackendSetup,
    BuildError,
    RobotReading,
)
from coopgrasp.config.components import IdealBackendConfig
from coopgrasp.control.motion import EE_POSITION


def contact_force_n(
    depth_m: float, depth_rate_m_s: float, stiffness_n_per_m: float, damping_n_s_per_m: float
) -> float:
    """Eq. 4 with damping: compressive force (N) of a contact `depth_m` deep, never pulling."""
    if depth_m <= 0.0:
        return 0.0
    return max(0.0, stiffness_n_per_m * depth_m + damping_n_s_per_m * depth_rate_m_s)


class IdealBackend:
    """Point end effectors pinching a rigid object through linear contact springs."""

    command_kind = EE_POSITION
    supports = frozenset({PUSH_OBJECT, WITHDRAW_SUPPORT, SET_OBJECT_STIFFNESS, DISPLACE_OBJECT})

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
        self.axis = self.approach[0].copy()  # the grasp axis the object moves along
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
        self.ee = np.zeros((n, 3))
        self.cmd = np.zeros((n, 3))
        self.depth = np.zeros(n)
        self.reset()

    def reset(self) -> None:
        """Robots at their starts, object at its true position and at rest."""
        self.ee[:] = self.initial_ee
        self.cmd[:] = self.initial_ee
        self.obj = self.initial_object.copy()
        self.obj_s = 0.0  # displacement along the grasp axis (m)
        self.obj_v = 0.0  # velocity along the grasp axis (m/s)
        self.stiffness = self.initial_stiffness
        self.external = np.zeros(3)
        self.present = True  # False once a contact-loss fault took the object out of the grasp
        self.depth[:] = self._depths()
        self._refresh(np.zeros(len(self.readings)))

    def _depths(self) -> np.ndarray:
        if not self.present:
            return np.full(len(self.readings), -1.0)
        centre = self.initial_object + self.axis * self.obj_s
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
        """Move the end effectors, integrate the object (semi-implicit Euler), refresh forces."""
        dt = self.dt_s
        self.ee += self.blend * (self.cmd - self.ee)
        depth_prev = self.depth.copy()
        self.depth[:] = self._depths()
        rate = (self.depth - depth_prev) / dt
        self._refresh(rate)
        if not self.config.object_fixed:
            push = sum(
                r.force_true_n * (self.approach[i] @ self.axis) for i, r in enumerate(self.readings)
            )
            accel = (push + self.external @ self.axis) / self.mass_kg
            self.obj_v += accel * dt
            self.obj_s += self.obj_v * dt
        if self.present:
            self.obj = self.initial_object + self.axis * self.obj_s

    def object_position(self) -> np.ndarray:
        """True object centre (world, m)."""
        return self.obj

    def add_object_force(self, force_n: np.ndarray) -> None:
        """Add an external force (world, N); only its grasp-axis component acts."""
        self.external = self.external + np.asarray(force_n, float)

    def withdraw_support(self) -> None:
        """The ideal object has no gravity along the grasp axis: nothing to withdraw."""

    def set_object_stiffness(self, stiffness_n_per_m: float) -> None:
        """Change the true contact stiffness K_o (N/m)."""
        self.stiffness = float(stiffness_n_per_m)

    def displace_object(self, offset_m: np.ndarray) -> None:
        """Move the object: along the grasp axis it slides; across it, it leaves the grasp."""
        offset = np.asarray(offset_m, float)
        along = float(offset @ self.axis)
        self.obj_s += along
        if np.linalg.norm(offset - along * self.axis) > float(np.min(self.half_width)):
            self.present = False
        self.obj = (
            self.initial_object
            + self.axis * self.obj_s
            + (offset - along * self.axis) * (not self.present)
        )

    def close(self) -> None:
        """Nothing to release."""
