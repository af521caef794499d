"""Every code of control/safety.py reached on every control path with the same event at the
same tick (docs/safety.md, "Which checks run where"): the Python reference, the compiled tick
tick by tick, and spans where the backend has a native step (ideal, MuJoCo). Faults are natural
(a configuration that makes the check fire) wherever one exists; the two rows marked
`injected` use SensorFaults, for a simulated sensor never goes NaN or stale by itself (on
hardware a stale state is natural: the scripted-device rows below)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from coopgrasp import native
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import _robot_steps
from tests.backends.hardware.conftest import HW
from tests.backends.hardware.test_backend import DT_NS, _device_data
from tests.conftest import ROOT
from tests.native.paths import assert_same_runs, run_paths, safety_events

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())

NOISY_CALIBRATED = (
    "robots.serial.sensor={type: flexiforce_a201, full_scale_n: 10, noise_n: 2.0, "
    "calibration: {procedure: {loads_n: [0.5, 1, 2], hold_s: 1}}}"
)  # re-zeroed on a noisy unloaded mean: a reading of 0 maps below -negative_force_n
FAR = "robots.serial.trajectory.points.1.position_m"

#: (action, code) -> (experiment, backend, overrides): a simulated run that reaches it
SIMULATED = {
    ("SAFE_STOP", "force.not_finite"): (  # injected
        "ideal_grasp", None,
        ["duration_s=1.5", "events=[{type: sensor_fault, robot: serial, fault: nan, t_s: 1.2}]"],
    ),
    ("SAFE_STOP", "force.saturated"): (
        "ideal_grasp", None,
        ["duration_s=1.5", "robots.serial.sensor={type: flexiforce_a201, range_n: 1.0}", "robots.serial.safety={max_force_n: 1.0}"],
    ),
    ("SAFE_STOP", "force.over_limit"): ("ideal_grasp", None, ["duration_s=1.5", "safety.max_force_n=0.9"]),
    ("SAFE_STOP", "force.negative"): (
        "ideal_grasp", None, ["duration_s=0.5", NOISY_CALIBRATED, "robots.serial.safety={max_force_n: 3.0}"]
    ),
    ("HOLD", "sensor.stale"): (  # injected
        "ideal_grasp", None,
        ["duration_s=1.5", "events=[{type: sensor_fault, robot: serial, fault: dropout, t_s: 1.2, duration_s: 0.03}]"],
    ),
    ("SAFE_STOP", "sensor.stale"): (  # injected
        "ideal_grasp", None,
        ["duration_s=1.5", "events=[{type: sensor_fault, robot: serial, fault: dropout, t_s: 1.2}]"],
    ),
    ("SAFE_STOP", "sensor.stuck"): (
        "ideal_grasp", None,
        ["duration_s=3", "robots.serial.sensor={type: flexiforce_a201, adc_bits: 4, full_scale_n: 10}"],
    ),
    ("CLAMP", "offset.limit"): (
        "ideal_grasp", None, ["duration_s=3", "safety.max_offset_m=0.002", "object.position_m=[0, 0.6, 0.1]"]
    ),
    ("SAFE_STOP", "offset.not_finite"): (
        "ideal_grasp", None,
        ["duration_s=0.5", "robots.serial.controller.gamma=1e306",
         "robots.serial.controller.force_ref_n=1e10", "safety.max_force_n=1e12"],
    ),
    ("SAFE_STOP", "command.not_finite"): (  # X_d overflows: two terms of 1e308 m
        "ideal_grasp", None,
        ["duration_s=0.5", "robots.serial.trajectory={type: sum, terms: ["
         "{type: waypoints, points: [{t_s: 0, position_m: [1e308, 0.25, 0.1]}]},"
         "{type: waypoints, points: [{t_s: 0, position_m: [1e308, 0, 0]}]}]}"],
    ),
    ("CLAMP", "command.step"): ("ideal_grasp", None, ["duration_s=1", "safety.max_step_m=0.00001"]),
    ("CLAMP", "command.workspace"): (
        "ideal_grasp", None,
        ["duration_s=0.5", "safety.workspace_min_m=[-0.03, 0, 0]", "safety.workspace_max_m=[0.03, 1, 1]"],
    ),
    ("HOLD", "ik.unreachable"): (
        "stable_grasp", "mujoco",
        ["duration_s=1.3", f"{FAR}=[0.021, 0.9, 0.1]", "safety.max_joint_velocity_fraction=100"],
    ),
    ("SAFE_STOP", "ik.unreachable"): (
        "stable_grasp", "mujoco",
        ["duration_s=1.6", f"{FAR}=[0.021, 0.9, 0.1]", "safety.max_joint_velocity_fraction=100"],
    ),
    ("SAFE_STOP", "joint.position"): ("stable_grasp", "mujoco", ["duration_s=1.4", f"{FAR}=[0.5, 0.25, 0.1]"]),
    ("SAFE_STOP", "joint.velocity"): (
        "stable_grasp", "mujoco", ["duration_s=1.0", "safety.max_joint_velocity_fraction=0.02"]
    ),
}  # fmt: skip

#: rows whose physics amplifies rounding: the serial arm stretched towards a target out of
#: reach is near its singularity, where the 1e-9 difference of the two IK implementations grew
#: to 17 rad/s of joint velocity within 40 ms (measured); their events must still agree, and
#: the native tick and the span to the bit
CHAOTIC = {("HOLD", "ik.unreachable"), ("SAFE_STOP", "ik.unreachable")}

#: (action, code) reached on the hardware backend, from scripted device data (below)
HARDWARE = {
    ("HOLD", "sensor.stale"),
    ("SAFE_STOP", "joint.not_finite"),
    ("SAFE_STOP", "loop.overruns"),
    ("SAFE_STOP", "link.disconnected"),
    ("SAFE_STOP", "link.stale"),
}


def _codes_of_safety_py() -> set[str]:
    """Every code control/safety.py can decide (joint codes without their [joint] suffix)."""
    text = (ROOT / "coopgrasp" / "control" / "safety.py").read_text()
    return set(
        re.findall(r'f?"((?:force|sensor|offset|command|joint|ik|loop)\.[a-z_]+)[\["]', text)
    )


def test_the_table_covers_every_code_of_the_supervisor() -> None:
    """A code added to safety.py without a row here fails."""
    covered = {code for _, code in SIMULATED} | {code for _, code in HARDWARE}
    codes = _codes_of_safety_py()
    assert len(codes) >= 14, codes  # the pattern still finds them
    assert codes <= covered, codes - covered


def _code(code: str) -> str:
    return code.split("[")[0]


@pytest.mark.slow
@pytest.mark.parametrize("key", list(SIMULATED), ids=lambda k: f"{k[0]}:{k[1]}")
def test_every_code_is_reached_on_every_path_at_the_same_tick(registries, key) -> None:
    action, code = key
    experiment, backend, overrides = SIMULATED[key]
    runs = run_paths(registries, experiment, overrides, backend)
    assert_same_runs(runs, key not in CHAOTIC)  # the same events (code, tick, values)
    for name, (_, result) in runs.items():
        got = {(ev.split(".")[1].upper(), _code(c)) for _, ev, c in safety_events(result)}
        assert key in got, (name, got)
    if key[0] == "SAFE_STOP":
        first = [c for _, ev, c in safety_events(runs["python"][1]) if ev == "safety.safe_stop"]
        assert _code(first[0]) == code


# --- hardware: scripted device data through the backend's conversion (no port opened) ----


def _hardware_run(registries, use_native: bool, fault: str, ticks: int = 900):
    """stable_grasp_hw for `ticks` ticks on the scripted devices of tests/backends/hardware
    (test_backend.py), with one fault from tick 600 (serial robot): the loop's body as
    pipeline/runner.py runs it, the supervisor's overrun check included."""
    loaded = load_experiment(HW, registries)
    runtime = build(loaded, registries, connect=False, native=use_native)
    backend, sup, h = runtime.backend, runtime.supervisor, runtime.history
    from coopgrasp.backends.hardware.backend import _ee_position

    for reading in backend.readings:
        reading.fault = reading.fault_code = ""
    backend.fk = [_ee_position(kin, native=False) for kin in backend.kinematics]
    n = len(runtime.channels)
    x_d, x_c = np.zeros((n, 3)), np.zeros((n, 3))
    steps = _robot_steps(runtime, x_d, x_c)
    forces = np.zeros(n)
    at = 600
    for k in range(ticks):
        now = (k + 1) * DT_NS
        for i, d in enumerate(backend.drivers):
            kin = backend.kinematics[i]
            d.q_rad[:], d.dq_rad_s[:], d.force_n = _device_data(k, i, kin.home_q[kin.act])
            d.received_ns = now - 1000
            d.command_seq, d.acked = (None, 0)
            if i == 1 and k >= at:
                if fault == "sensor.stale" and k < at + 5:
                    d.command_seq, d.acked = (1, 0)  # not the answer to the last command
                elif fault == "joint.not_finite" and k == at:
                    d.dq_rad_s[0] = math.nan
                elif fault == "link.disconnected" and k == at:
                    d.fault, d.fault_code = f"{d.port}: the device is gone (test)", fault
                elif fault == "link.stale":
                    d.received_ns = now - 10 * DT_NS - int(backend.config.link_timeout_s * 1e9)
        backend._refresh(now)
        t = k * DT_NS * 1e-9
        for i in range(n):
            forces[i] = steps[i](k, t)
        h.record(k, k * DT_NS, forces, x_d, x_c, backend.object_position())
        if fault == "loop.overruns" and at <= k < at + 20:
            sup.overruns(t, k - at + 1)  # the wall clock's count of late ticks in a row
    for ch in runtime.channels:
        if ch.native is not None:
            ch.native.release()
    return runtime


@pytest.mark.parametrize("key", sorted(HARDWARE), ids=lambda k: f"{k[0]}:{k[1]}")
def test_every_hardware_code_is_reached_on_both_paths_at_the_same_tick(registries, key) -> None:
    action, code = key
    rp = _hardware_run(registries, False, code)
    rn = _hardware_run(registries, True, code)
    assert rn.control_path == "native"
    ev = [[(e.t_s, e.name, e.values) for e in r.supervisor.events] for r in (rp, rn)]
    assert ev[0] == ev[1]
    assert rp.supervisor.counts == rn.supervisor.counts
    got = {(e.name.split(".")[1].upper(), _code(e.values["code"])) for e in rn.supervisor.events}
    assert key in got, got
    n = rp.history.count
    for col in ("force", "x_r", "x_c", "x_d"):
        np.testing.assert_allclose(
            getattr(rn.history, col)[:n], getattr(rp.history, col)[:n], rtol=0, atol=1e-9
        )
    assert all(ch.native.native_ticks > 500 for ch in rn.channels)
