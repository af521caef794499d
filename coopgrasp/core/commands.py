"""What a motion controller emits and a backend takes (checked when the pipeline is built)."""

from __future__ import annotations

from enum import StrEnum


class CommandKind(StrEnum):
    """The meaning of a command array."""

    EE_POSITION = "ee_position"  # a world position (m) the end effector should go to
    JOINT_TORQUE = "joint_torque"  # actuated joint torques (N*m)
