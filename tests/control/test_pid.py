"""The joint PID law (eq. 12) against the closed forms of a driven inertia."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopgrasp.control.pid import PidGains, pid_step


def _simulate(gains: PidGains, inertia: float, q_d: float, disturbance: float, t_end: float):
    """One joint I q'' = tau + d, PID at 10 kHz (semi-implicit Euler): the q(t) samples."""
    dt = 1e-4
    q = dq = 0.0
    integral = np.zeros(1)
    out = []
    target, zero = np.array([q_d]), np.zeros(1)
    for _ in range(int(round(t_end / dt))):
        tau, integral = pid_step(gains, integral, target, zero, np.array([q]), np.array([dq]), dt)
        dq += (float(tau[0]) + disturbance) / inertia * dt
        q += dq * dt
        out.append(q)
    return np.array(out), dt


def test_pd_step_response_has_the_second_order_overshoot_and_peak_time() -> None:
    inertia, kp, kd = 1e-3, 4.0, 0.02  # omega_n = 63.2 rad/s, zeta = 0.158
    gains = PidGains(np.array([kp]), np.array([kd]), np.array([0.0]), 1.0)
    q, dt = _simulate(gains, inertia, 0.1, 0.0, 2.0)
    wn = math.sqrt(kp / inertia)
    zeta = kd / (2.0 * math.sqrt(kp * inertia))
    overshoot = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    t_peak = math.pi / (wn * math.sqrt(1.0 - zeta * zeta))
    k = int(np.argmax(q))
    assert q[k] / 0.1 - 1.0 == pytest.approx(overshoot, rel=0.01)
    assert (k + 1) * dt == pytest.approx(t_peak, rel=0.01)
    assert q[-1] == pytest.approx(0.1, abs=1e-6)


def test_a_constant_load_leaves_d_over_kp_with_pd_and_nothing_with_the_integral() -> None:
    inertia, kp, kd, load = 1e-3, 4.0, 0.1, 0.2  # N*m: PD settles 0.05 rad short
    pd = PidGains(np.array([kp]), np.array([kd]), np.array([0.0]), 1.0)
    pid = PidGains(np.array([kp]), np.array([kd]), np.array([8.0]), 1.0)
    q_pd, _ = _simulate(pd, inertia, 0.0, load, 2.0)
    q_pid, _ = _simulate(pid, inertia, 0.0, load, 8.0)
    assert q_pd[-1] == pytest.approx(load / kp, rel=1e-3)
    assert abs(q_pid[-1]) < 1e-4


def test_the_integral_is_bounded_and_the_derivative_acts_on_the_signals() -> None:
    gains = PidGains(np.array([2.0, 3.0]), np.array([0.5, 0.25]), np.array([1.0, 1.0]), 0.01)
    integral = np.zeros(2)
    q_d, q = np.array([1.0, -1.0]), np.zeros(2)
    for _ in range(1000):  # a large error held for 1 s would integrate to 1 rad*s
        tau, integral = pid_step(gains, integral, q_d, np.zeros(2), q, np.zeros(2), 0.001)
    assert integral.tolist() == [0.01, -0.01]
    assert tau.tolist() == pytest.approx([2.0 + 0.01, -3.0 - 0.01])
    # Kd (dq_d - dq): a joint moving at the desired velocity gets no damping torque
    tau, _ = pid_step(gains, np.zeros(2), q, np.array([1.0, 2.0]), q, np.array([1.0, 2.0]), 0.001)
    assert tau.tolist() == [0.0, 0.0]
    tau, _ = pid_step(gains, np.zeros(2), q, np.zeros(2), q, np.array([1.0, -2.0]), 0.001)
    assert tau.tolist() == pytest.approx([-0.5, 0.5])
