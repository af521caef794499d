"""Joint PID (the paper's eq. 12) and the motion controller around it: q_d = IK(X_c)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from coopgrasp.config.components import JointPidConfig
from coopgrasp.core.commands import CommandKind


class PidGains(NamedTuple):
    """Diagonal gains, one entry per joint."""

    kp: np.ndarray  # N*m/rad
    kd: np.ndarray  # N*m*s/rad
    ki: np.ndarray  # N*m/(rad*s)
    integral_limit: float  # bound on |integral of e| (rad*s)


def pid_step(
    gains: PidGains,
    integral: np.ndarray,
    q_d: np.ndarray,
    dq_d: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    dt_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """tau = Kp e + Kd de/dt + Ki int(e), e = q_d - q (rad); returns (tau in N*m, new integral).

    The derivative is taken on the signals (dq_d - dq), not by differencing e.
    """
    e = q_d - q
    limit = gains.integral_limit
    # minimum/maximum: np.clip's dispatch costs several times the arithmetic at these sizes
    integral = np.minimum(np.maximum(integral + e * dt_s, -limit), limit)
    tau = gains.kp * e + gains.kd * (dq_d - dq) + gains.ki * integral
    return tau, integral


class JointPidMotion:
    """IK of the commanded position each tick, then joint PID torques."""

    command_kind = CommandKind.JOINT_TORQUE

    def __init__(self, config: JointPidConfig, ctx: Any) -> None:
        from coopgrasp.core.errors import BuildError

        kin = ctx.kinematics
        if kin is None:
            raise BuildError((*ctx.path, "type"), "motion 'joint_pid' needs a robot spec (spec:)")
        n = kin.n_actuated
        if len(config.kp) != n:
            raise BuildError(
                (*ctx.path, "kp"), f"give {n} gains (one per actuated joint), got {len(config.kp)}"
            )
        self.kin = kin.solver()  # its own warm start: the recorder or a backend never moves it
        self.gains = PidGains(
            np.asarray(config.kp, float),
            np.asarray(config.kd, float),
            np.asarray(config.ki, float),
            config.integral_limit_rad_s,
        )
        self.gravity = config.gravity_compensation
        self.approach = ctx.approach
        # the IK targets the tip's centre, a radius behind its leading point
        self.tip_offset = kin.robot.spec.tip_radius_m * np.asarray(ctx.approach, float)
        self.R = kin.orientation_for(self.approach) if kin.rot_rows else None
        self.ik_failures = 0
        self.last_ik = None
        self.target_ok = True
        self.reset(None)

    @property
    def q_target(self) -> np.ndarray:
        """q_d = IK(X_c), the PID's target (rad)."""
        return self.q_d

    def reset(self, reading: Any) -> None:
        """Start from the measured (or home) configuration with an empty integral."""
        q = self.kin.home_q[self.kin.act] if reading is None else reading.q_rad
        self.q_d = np.array(q, float)
        self.integral = np.zeros_like(self.q_d)
        self.dq_d = np.zeros_like(self.q_d)

    def command(self, t_s: float, x_c: np.ndarray, reading: Any, dt_s: float) -> np.ndarray:
        """Joint torques (N*m) driving the fingertip's leading point to X_c (world, m)."""
        res = self.kin.ik(x_c - self.tip_offset, self.R, self.q_d)
        self.last_ik = res
        self.target_ok = res.ok
        previous = self.q_d
        if res.ok:
            self.q_d = res.q
        else:
            self.ik_failures += 1  # keep the last reachable q_d
        self.dq_d = (self.q_d - previous) / dt_s
        tau, self.integral = pid_step(
            self.gains, self.integral, self.q_d, self.dq_d, reading.q_rad, reading.dq_rad_s, dt_s
        )
        if self.gravity:
            tau = tau + self.kin.gravity_torque(reading.q_rad)
        return tau
