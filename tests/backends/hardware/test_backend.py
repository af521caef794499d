"""The hardware backend's robots on the native control path equal the Python path, tick by tick.

The same scripted device data (joint angles, velocities, the boards' calibrated forces, states
that are not the answer to the last command, a failed link) is fed through the backend's own
conversion (`_refresh`: forward kinematics of the measured joints, ages, link faults) into two
runtimes of stable_grasp_hw, one per control path; their History rows, torques and supervisor
events must agree. No port is opened (connect=False): the devices' data is the script.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopgrasp import native
from coopgrasp.backends.hardware.backend import _ee_position
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import _robot_steps
from tests.backends.hardware.conftest import HW

needs_native = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())
DT_NS = 1_000_000  # stable_grasp_hw's 1 kHz
STALE = range(700, 706)  # ticks whose state is not the answer to the last command (HOLD)
FAULT_AT = 1500  # the serial robot's link fails here (SAFE_STOP), the ramp runs after it


def _device_data(k: int, i: int, home: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Tick k's joint angles (rad), velocities (rad/s) and calibrated force (N) of robot i: the
    joints wander near home, the force rises to about 1 N with quantisation-like steps."""
    t = k * DT_NS * 1e-9
    phase = np.arange(home.size) + i
    q = home + 0.01 * np.sin(2.0 * t + phase) * min(1.0, t)
    dq = 0.02 * np.cos(2.0 * t + phase) * min(1.0, t)
    force = round(1.05 * (1.0 - math.exp(-t / 0.8)) * 102.3 + 0.6 * math.sin(37.0 * t)) / 102.3
    return q, dq, force


def _feed(runtime, k: int) -> None:
    """Put tick k's scripted data into the drivers and let the backend convert it."""
    backend = runtime.backend
    now = (k + 1) * DT_NS
    for i, d in enumerate(backend.drivers):
        kin = backend.kinematics[i]
        d.q_rad[:], d.dq_rad_s[:], d.force_n = _device_data(k, i, kin.home_q[kin.act])
        d.received_ns = now - 1000
        # a state that does not acknowledge the last command is 1 us old: the supervisor HOLDs
        d.command_seq, d.acked = (1, 0) if k in STALE else (None, 0)
        if i == 1 and k == FAULT_AT:
            d.fault, d.fault_code = f"{d.port}: the device is gone (test)", "link.disconnected"
    backend._refresh(now)


def _run(registries, use_native: bool, ticks: int):
    loaded = load_experiment(HW, registries)
    runtime = build(loaded, registries, connect=False, native=use_native)
    backend = runtime.backend
    for reading in backend.readings:  # no device was asked for a state at the build
        reading.fault = reading.fault_code = ""
    # the same measurements for both control paths: Pinocchio's forward kinematics of the
    # measured joints (the compiled one agrees to 1e-9 m, tested below, but a SAFE_STOP backs
    # off from the measured position, so a difference at that level would reach the torques)
    backend.fk = [_ee_position(kin, native=False) for kin in backend.kinematics]
    n = len(runtime.channels)
    x_d, x_c = np.zeros((n, 3)), np.zeros((n, 3))
    steps = _robot_steps(runtime, x_d, x_c)
    torques = np.zeros((ticks, sum(d.n for d in runtime.backend.drivers)))
    forces, h = np.zeros(n), runtime.history
    for k in range(ticks):  # the loop's body (pipeline/runner.py) without the wall clock
        _feed(runtime, k)
        for i in range(n):
            forces[i] = steps[i](k, k * DT_NS * 1e-9)
        h.record(k, k * DT_NS, forces, x_d, x_c, runtime.backend.object_position())
        torques[k] = np.concatenate(runtime.backend.torque)
    for ch in runtime.channels:
        if ch.native is not None:
            ch.native.release()
    return runtime, torques


@needs_native
def test_hardware_robots_run_native_and_equal_the_python_path(registries) -> None:
    ticks = FAULT_AT + 300
    rp, tau_p = _run(registries, False, ticks)
    rn, tau_n = _run(registries, True, ticks)
    assert rp.control_path == "python" and rn.control_path == "native"
    hp, hn = rp.history, rn.history
    same = np.testing.assert_allclose  # NaN (the unknown true force) where the other has NaN
    for field in ("force", "force_true", "x_r", "x_d", "x_c", "x", "error"):
        same(
            getattr(hn, field)[:ticks], getattr(hp, field)[:ticks], rtol=0, atol=1e-9, err_msg=field
        )
    for i in range(len(rp.channels)):
        for field in ("q_d", "tau", "q", "dq"):
            same(
                getattr(hn, field)[i][:ticks],
                getattr(hp, field)[i][:ticks],
                rtol=0,
                atol=1e-9,
                err_msg=f"{field}[{i}]",
            )
    same(tau_n, tau_p, rtol=0, atol=1e-9, err_msg="commanded torques")
    assert np.isnan(hn.force_true[:ticks]).all()  # nobody knows the true force on hardware
    assert [(e.t_s, e.name, e.values) for e in rp.supervisor.events] == [
        (e.t_s, e.name, e.values) for e in rn.supervisor.events
    ]
    assert rp.supervisor.counts == rn.supervisor.counts
    assert rn.supervisor.counts.get("HOLD:sensor.stale", 0) >= len(STALE)
    assert rn.supervisor.stop_reason and "gone" in rn.supervisor.stop_reason
    # the compiled path really ran, and handed back exactly what is the supervisor's to judge
    for ch in rn.channels:
        assert ch.native.native_ticks >= FAULT_AT - len(STALE) - 50, ch.native.handed_back
        assert ch.native.handed_back.get("stale", 0) == len(STALE)
    assert {"link", "stopped"} <= set(rn.channels[1].native.handed_back)


@needs_native
def test_the_compiled_forward_kinematics_of_measured_joints_equals_pinocchio(registries) -> None:
    """The backend's end-effector position from the measured joints: one compiled call (closure
    solve and FK) where the native path runs, Pinocchio's `Kinematics.fk` otherwise."""
    runtime = build(load_experiment(HW, registries), registries, connect=False)
    rng = np.random.default_rng(5)
    for kin in runtime.backend.kinematics:
        compiled, python = _ee_position(kin, native=True), _ee_position(kin, native=False)
        assert compiled.__name__ != python.__name__  # the compiled one really is compiled
        home = kin.home_q[kin.act]
        for _ in range(200):
            q = home + rng.uniform(-0.15, 0.15, home.size)
            a, b = np.zeros(3), np.zeros(3)
            compiled(q, a)
            python(q, b)
            assert np.abs(a - b).max() < 1e-9, (q, a, b)  # the closure's tolerance, 1e-9


def test_late_commands_count_what_the_devices_clocks_saw(registries) -> None:
    """Commands in a row that a device applied for longer than 1.5 periods by its own clock
    (the overrun stop's count on hardware); one on time resets it; a repeated acknowledgement
    (no new command applied) changes nothing."""
    runtime = build(load_experiment(HW, registries), registries, connect=False)
    backend, dt = runtime.backend, runtime.experiment.dt_s
    parallel, serial = backend.drivers
    held = [dt, 2 * dt, 3 * dt, 3 * dt, dt, 1.6 * dt]
    counts = []
    for k, h in enumerate(held):
        serial.acked, serial.command_held_s = k, h
        parallel.acked, parallel.command_held_s = k, dt
        backend._refresh(0)
        if k == 2:  # the same acknowledgement again: nothing new to judge
            backend._refresh(0)
        counts.append(backend.late_commands())
    assert counts == [0, 1, 2, 3, 0, 1]
