"""Motion controllers: commanded end-effector position X_c -> a backend command."""

from __future__ import annotations

import numpy as np

from coopgrasp.config.components import EePositionMotionConfig

#: Command kinds a motion controller can emit and a backend can take.
EE_POSITION = "ee_position"  # a world position (m) the end effector should go to
JOINT_TORQUE = "joint_torque"  # actuated joint torques (N*m)


class EePositionMotion:
    """Passes X_c through: for backends that position the end effector themselves (ideal)."""

    command_kind = EE_POSITION

    def __init__(self, config: EePositionMotionConfig, ctx: object = None) -> None:
        self._cmd = np.zeros(3)

    def reset(self, reading: object) -> None:
        """Nothing to reset."""

    def command(self, t_s: float, x_c: np.ndarray, reading: object, dt_s: float) -> np.ndarray:
        """The command: X_c itself (world frame, m)."""
        self._cmd[:] = x_c
        return self._cmd
