"""One robot's chain for one tick: sense -> control -> actuate, writing its History row.

A closure over everything the chain touches (looked up once when the loop starts, not per
tick): the hot loop allocates nothing and pays one call per robot.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from coopgrasp.control.safety import Supervisor
from coopgrasp.core.history import History
from coopgrasp.core.protocols import Backend
from coopgrasp.pipeline.faults import SensorFaults

#: step(row, t_s) -> the measured force used this tick (N); row: this tick's History row
RobotStep = Callable[[int, float], float]


def robot_step(
    i: int,
    channel,  # pipeline.build.Channel
    backend: Backend,
    supervisor: Supervisor,
    faults: SensorFaults,
    target_offset: np.ndarray,
    history: History,
    x_d: np.ndarray,
    x_c: np.ndarray,
    dt_s: float,
) -> RobotStep:
    """The tick function of robot i; x_d and x_c are its rows of the loop's (n, 3) buffers."""
    read, command = backend.read, backend.command
    sensor, controller, motion = channel.sensor, channel.controller, channel.motion
    position = channel.trajectory.position
    sense, limit, check = supervisor.sense, supervisor.command, supervisor.check
    offset_of = supervisor.offset_m
    apply_faults = faults.apply
    q, dq, tau, q_d = history.q[i], history.dq[i], history.tau[i], history.q_d[i]
    x, force_true, x_r = history.x, history.force_true, history.x_r
    force_ref, error = history.force_ref, history.error

    def step(k: int, t: float) -> float:  # k: the History row (History.slot of the tick)
        r = read(i)
        if r.fault:  # a hardware link failed: stop, naming the port
            supervisor.link(i, t, r.fault_code, r.fault)
        f, age = apply_faults(t, sensor.read(t, r.force_true_n))
        if r.age_s > age:
            age = r.age_s
        position(t, x_d)
        np.add(x_d, target_offset, out=x_d)
        # a sample the supervisor refuses HOLDs: X_r stays as it was
        raw = controller.step(f, dt_s) if sense(i, t, f, age) else None
        limit(i, t, raw, controller.clamped, x_d, x_c)
        command(i, motion.command(t, x_c, r, dt_s))
        check(i, t, motion.target_ok, r.q_rad, r.dq_rad_s)
        q[k] = r.q_rad
        dq[k] = r.dq_rad_s
        tau[k] = r.tau_nm
        q_d[k] = motion.q_target
        x[k, i] = r.ee_position_m
        force_true[k, i] = r.force_true_n
        x_r[k, i] = offset_of(i)
        force_ref[k, i] = controller.force_ref_n
        error[k, i] = controller.last_error_n
        return f

    return step
