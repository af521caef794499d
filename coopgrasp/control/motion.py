"""Motion controllers: commanded end-effector position X_c -> a backend command."""

from __future__ import annotations

from typing import Any

import numpy as np

from coopgrasp.config.components import EePositionMotionConfig, KinematicMotionConfig
from coopgrasp.core.commands import CommandKind


class EePositionMotion:
    """Passes X_c through: for backends that position the end effector themselves (ideal)."""

    command_kind = CommandKind.EE_POSITION

    def __init__(self, config: EePositionMotionConfig, ctx: Any = None) -> None:
        self._cmd = np.zeros(3)
        self.q_target = np.zeros(0)  # no joint target: the backend positions the end effector
        self.target_ok = True  # no IK here: every target is taken

    def reset(self, reading: object) -> None:
        """Nothing to reset."""

    def command(self, t_s: float, x_c: np.ndarray, reading: object, dt_s: float) -> np.ndarray:
        """The command: X_c itself (world frame, m)."""
        self._cmd[:] = x_c
        return self._cmd


class KinematicMotion:
    """q_d = IK(X_c) each tick; commands the end-effector position FK(q_d) (perfect joints).

    An unreachable X_c keeps the last reachable configuration (counted in `ik_failures`).
    """

    command_kind = CommandKind.EE_POSITION

    def __init__(self, config: KinematicMotionConfig, ctx: Any) -> None:
        from coopgrasp.core.errors import BuildError

        if ctx.kinematics is None:
            raise BuildError((*ctx.path, "type"), "motion 'kinematic' needs a robot spec (spec:)")
        self.kin = ctx.kinematics.solver()  # its own warm start: nobody else moves it
        self.approach = ctx.approach
        # the IK targets the tip's centre, a radius behind its leading point
        self.tip_offset = self.kin.robot.spec.tip_radius_m * np.asarray(ctx.approach, float)
        self.R = self.kin.orientation_for(self.approach) if self.kin.rot_rows else None
        self.q = self.kin.home_q[self.kin.act].copy()
        self.ik_failures = 0
        self.last_ik = None
        self.target_ok = True
        self._cmd = np.zeros(3)

    @property
    def q_target(self) -> np.ndarray:
        """The joint angles of the last reachable IK solution (rad)."""
        q: np.ndarray = self.q
        return q

    def reset(self, reading: object) -> None:
        """Start from home."""
        self.q = self.kin.home_q[self.kin.act].copy()

    def command(self, t_s: float, x_c: np.ndarray, reading: object, dt_s: float) -> np.ndarray:
        """The contact point of FK(IK(X_c)) (world, m)."""
        res = self.kin.ik(x_c - self.tip_offset, self.R, self.q)
        self.last_ik = res
        self.target_ok = res.ok
        if res.ok:
            self.q = res.q
        else:
            self.ik_failures += 1
        self._cmd[:] = self.kin.fk(self.q) + self.tip_offset
        return self._cmd
