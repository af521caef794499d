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


def model_gains(
    inertia: np.ndarray, bandwidth_hz: float, damping_ratio: float, integral_fraction: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-joint PD(+I) gains placing each joint of diagonal inertia M_ii (kg*m^2 or kg) at
    natural frequency omega = 2 pi bandwidth (rad/s) with damping ratio zeta:
    kp = M omega^2, kd = 2 zeta omega M, ki = integral_fraction kp omega."""
    omega = 2.0 * np.pi * bandwidth_hz
    kp = inertia * omega * omega
    return kp, 2.0 * damping_ratio * omega * inertia, integral_fraction * kp * omega


def joint_gains(config: JointPidConfig, kin: Any, path: tuple[str | int, ...]) -> PidGains:
    """The PID gains of `config` for this robot: explicit ones (checked against the number of
    actuated joints), else from the joint-space inertia at home (Pinocchio's CRBA)."""
    from coopgrasp.core.errors import BuildError

    n = kin.n_actuated
    names = [kin.robot.joint_names[i] for i in kin.act] if kin.robot.joint_names else []
    for key, gains in (("kp", config.kp), ("kd", config.kd), ("ki", config.ki)):
        if gains is not None and len(gains) != n:
            raise BuildError(
                (*path, key),
                f"give {n} gains (one per actuated joint: {', '.join(names)}), got {len(gains)}",
            )
    derived = (np.zeros(n),) * 3
    if config.bandwidth_hz is not None:
        derived = model_gains(
            np.diag(kin.joint_inertia(kin.home_q[kin.act])).copy(),
            config.bandwidth_hz,
            config.damping_ratio,
            config.integral_fraction,
        )
    kp, kd, ki = (
        np.asarray(g, float) if g is not None else d
        for g, d in zip((config.kp, config.kd, config.ki), derived, strict=True)
    )
    return PidGains(kp, kd, ki, config.integral_limit_rad_s)


class JointPidMotion:
    """IK of the commanded position each tick, then joint PID torques."""

    command_kind = CommandKind.JOINT_TORQUE

    def __init__(self, config: JointPidConfig, ctx: Any) -> None:
        from coopgrasp.core.errors import BuildError

        kin = ctx.kinematics
        if kin is None:
            raise BuildError((*ctx.path, "type"), "motion 'joint_pid' needs a robot spec (spec:)")
        self.kin = kin.solver()  # its own warm start: the recorder or a backend never moves it
        self.gains = joint_gains(config, self.kin, ctx.path)
        self.gravity = (
            config.bandwidth_hz is not None
            if config.gravity_compensation is None
            else config.gravity_compensation
        )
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
