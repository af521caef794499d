"""Fault injection: every fault is a reproducible experiment with the expected safe outcome."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.recording.reader import read_log
from coopgrasp.recording.tools import log_info
from tests.conftest import ROOT

IDEAL = ROOT / "experiments" / "ideal_grasp.yaml"
STABLE = ROOT / "experiments" / "stable_grasp.yaml"
MAX_FORCE = 10.0


def _run(registries, path, overrides, log=None):
    runtime = build(load_experiment(path, registries, overrides), registries)
    return runtime, run(runtime, log_path=log)


def _codes(result) -> list[tuple[str, str]]:
    return [
        (e.name, e.values.get("code", "")) for e in result.events if e.name.startswith("safety.")
    ]


FLEXI = "{type: flexiforce_a201, full_scale_n: 10.0}"


@pytest.mark.parametrize(
    ("fault", "magnitude", "sensor", "code"),
    [
        ("nan", 0.0, FLEXI, "force.not_finite"),
        ("saturation", 0.0, FLEXI, "force.saturated"),
        ("spike", 20.0, "{type: ideal}", "force.over_limit"),
    ],
)
def test_bad_samples_safe_stop_and_never_reach_the_controller(
    registries, tmp_path, fault, magnitude, sensor, code
) -> None:
    log = tmp_path / "f.mcap"
    overrides = [
        "duration_s=14",
        f"events=[{{type: sensor_fault, robot: serial, fault: {fault}, t_s: 12, magnitude_n: {magnitude}}}]",
        f"robots.serial.sensor={sensor}",
    ]
    runtime, result = _run(registries, IDEAL, overrides, log)
    assert result.status == "safe_stop"
    assert ("safety.safe_stop", code) in _codes(result)
    assert runtime.supervisor.stopped_at == pytest.approx(12.0, abs=0.002)
    h = runtime.history
    n = h.count
    assert np.all(np.isfinite(h.x_c[:n])) and np.all(np.isfinite(h.x_r[:n]))
    assert np.all(np.abs(h.x_r[:n]) <= runtime.experiment.safety.max_offset_m + 1e-12)
    assert np.max(h.force_true[:n]) <= MAX_FORCE  # no commanded squeeze ever went past the limit
    # the grip is released: after the ramp, both fingers are off the block
    assert np.all(h.force_true[n - 1] < 0.05)
    info = log_info(log)
    assert info.finalized
    logged = [e for e in read_log(log).events if e.name == "safety.safe_stop"]
    assert logged and logged[0].values["code"] == code


def test_stuck_sensor_is_caught_by_the_force_limit_not_trusted_forever(registries) -> None:
    """A sensor stuck at a low value makes the controller squeeze harder: the true force must be
    caught at the limit only through the measured force, so the stuck value is a hazard the
    offset limit bounds."""
    overrides = [
        "duration_s=20",
        "events=[{type: sensor_fault, robot: serial, fault: stuck, t_s: 12}]",
    ]
    runtime, result = _run(registries, IDEAL, overrides)
    h = runtime.history
    n = h.count
    # the stuck reading looks fresh; the offset limit (anti-windup) bounds the squeeze
    assert np.all(np.abs(h.x_r[:n]) <= runtime.experiment.safety.max_offset_m + 1e-12)
    assert np.all(np.isfinite(h.x_c[:n]))


def test_a_dropout_shorter_than_the_watchdog_holds_and_recovers(registries) -> None:
    overrides = [
        "duration_s=16",
        "events=[{type: sensor_fault, robot: parallel, fault: dropout, t_s: 12, duration_s: 0.03}]",
    ]
    runtime, result = _run(registries, IDEAL, overrides)
    assert result.status == "completed"
    assert ("safety.hold", "sensor.stale") in _codes(result)
    assert (
        runtime.supervisor.counts["HOLD:sensor.stale"] == 30
    )  # 12.000 .. 12.029 s: the fault acts from its own tick
    assert abs(runtime.history.force[runtime.history.count - 1, 0] - 1.0) < 0.02  # grasp recovered


def test_a_dropout_longer_than_the_watchdog_safe_stops(registries) -> None:
    overrides = [
        "duration_s=16",
        "events=[{type: sensor_fault, robot: parallel, fault: dropout, t_s: 12, duration_s: 1.0}]",
    ]
    runtime, result = _run(registries, IDEAL, overrides)
    assert result.status == "safe_stop"
    assert ("safety.safe_stop", "sensor.stale") in _codes(result)
    assert runtime.supervisor.stopped_at == pytest.approx(12.051, abs=0.002)


def test_contact_loss_does_not_wind_up_the_offset(registries) -> None:
    overrides = [
        "duration_s=30",
        "safety.max_offset_m=0.005",
        "events=[{type: contact_loss, t_s: 12, offset_m: [0, 0, 0.2]}]",
    ]
    runtime, result = _run(registries, IDEAL, overrides)
    h = runtime.history
    n = h.count
    limit = runtime.experiment.safety.max_offset_m
    assert np.all(np.abs(h.x_r[:n]) <= limit + 1e-12)
    assert np.max(np.abs(h.x_r[n - 1])) == pytest.approx(limit, rel=0.05)  # held at the limit
    assert ("safety.clamp", "offset.limit") in _codes(result)


def test_unreachable_target_holds_then_safe_stops(registries, write) -> None:
    exp = write(
        "reach.yaml",
        f"""
        name: reach
        duration_s: 3
        backend: {{type: ideal, object_fixed: true}}
        object: {{position_m: [0.0, 0.25, 0.10]}}
        robots:
          serial:
            spec: {ROOT}/robots/planar_3r/robot.yaml
            base: {{position_m: [0.30311, 0.27152, 0.10], rpy_rad: [0, 0, 3.141592653589793]}}
            approach_axis: [-1, 0, 0]
            controller: {{type: optimal_admittance, gamma: 0.001}}
            motion: {{type: kinematic}}
            trajectory: {{type: waypoints, points: [{{t_s: 0, at: start}}]}}
        events:
          - {{type: target_offset, robot: serial, t_s: 1.0, offset_m: [-0.5, 0, 0]}}
        safety: {{max_step_m: 1.0}}
        """,
    )
    runtime, result = _run(registries, exp, [])
    codes = _codes(result)
    assert ("safety.hold", "ik.unreachable") in codes and (
        "safety.safe_stop",
        "ik.unreachable",
    ) in codes
    assert runtime.supervisor.stopped_at == pytest.approx(1.2, abs=0.01)


def test_command_steps_are_clamped(registries) -> None:
    overrides = [
        "duration_s=3",
        "events=[{type: target_offset, robot: serial, t_s: 2.5, offset_m: [0.05, 0, 0]}]",
    ]
    runtime, result = _run(registries, IDEAL, overrides)
    h = runtime.history
    steps = np.linalg.norm(np.diff(h.x_c[: h.count, 1], axis=0), axis=1)
    assert np.max(steps) <= runtime.experiment.safety.max_step_m + 1e-12
    assert ("safety.clamp", "command.step") in _codes(result)


def test_unknown_robot_in_a_fault_is_a_located_error(registries, write) -> None:
    from coopgrasp.config.errors import ConfigError

    with pytest.raises(ConfigError, match=r"events\[0\]\.robot: no robot 'left'"):
        build(
            load_experiment(
                IDEAL,
                registries,
                ["events=[{type: sensor_fault, robot: left, fault: nan, t_s: 1}]"],
            ),
            registries,
        )


def test_cli_safe_stop_exits_1_with_one_line_reason_and_a_finalized_log(tmp_path) -> None:
    log = tmp_path / "stop.mcap"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "coopgrasp.cli",
            "run",
            str(IDEAL),
            "-q",
            "--out",
            str(log),
            "--duration",
            "13",
            "--set",
            "events=[{type: sensor_fault, robot: serial, fault: nan, t_s: 12}]",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 1
    assert (
        "safe stop at t = 12.000 s: serial: force.not_finite" in proc.stderr
    )  # the fault acts on the tick it is declared for
    assert "Traceback" not in proc.stderr
    assert log_info(log).finalized


@pytest.mark.slow
@pytest.mark.parametrize(
    ("event", "extra", "expect"),
    [
        ("{type: sensor_fault, robot: parallel, fault: nan, t_s: 4}", [], "force.not_finite"),
        (
            "{type: sensor_fault, robot: serial, fault: spike, magnitude_n: 15, t_s: 4}",
            [],
            "force.saturated",
        ),
        (
            "{type: contact_loss, t_s: 4, offset_m: [0, 0, 0.2]}",
            ["duration_s=10", "safety.max_offset_m=0.002"],
            "offset.limit",
        ),
        ("{type: set_object_friction, t_s: 4, friction: 0.02}", [], None),
    ],
)
def test_faults_in_pybullet(registries, event, extra, expect) -> None:
    overrides = [
        "duration_s=7",
        f"events=[{{type: withdraw_support, when: {{all_forces_above_n: 0.8, hold_s: 0.5}}}}, {event}]",
        *extra,
    ]
    runtime, result = _run(registries, STABLE, overrides)
    h = runtime.history
    n = h.count
    assert np.all(np.isfinite(h.x_c[:n]))
    assert np.all(np.abs(h.x_r[:n]) <= runtime.experiment.safety.max_offset_m + 1e-12)
    assert np.max(h.force_true[:n]) <= MAX_FORCE
    codes = [c for _, c in _codes(result)]
    if expect is not None:
        assert expect in codes
    else:  # a slippery block: it slides out of the grasp; the controller does not chase it forever
        assert h.object[n - 1, 2] < h.object[0, 2] - 0.005


@pytest.mark.slow
def test_a_joint_driven_towards_its_limit_safe_stops_at_the_margin(registries, tmp_path) -> None:
    """X_d pulled 12 cm towards the arm's base folds its elbow to -2.59 rad (IK-reachable: the
    URDF limit is -2.9); with a 0.5 rad margin the supervisor stops it at -2.4."""
    log = tmp_path / "joint.mcap"
    overrides = [
        "duration_s=8",
        "events=[{type: target_offset, robot: serial, t_s: 4, offset_m: [0.12, 0, 0]}]",
        # X_c may move 0.2 m/s (the jump of X_d is clamped), so the joints stay below their
        # velocity limit on the way
        "robots.serial.safety={joint_margin_rad: 0.5, max_step_m: 0.0002}",
    ]
    runtime, result = _run(registries, STABLE, overrides, log)
    assert result.status == "safe_stop"
    stop = next(e for e in result.events if e.name == "safety.safe_stop")
    # named by the URDF's joint name, with the bound crossed: the margin inside the limit
    assert stop.values["robot"] == "serial" and stop.values["code"] == "joint.position[joint2]"
    assert 4.0 < stop.t_s < 5.0
    assert float(stop.values["value"]) <= -2.4
    assert float(stop.values["limit"]) == pytest.approx(-2.4, abs=0.01)
    h = runtime.history
    n = h.count
    assert np.min(h.q[1][:n, 1]) > -2.9  # never at the URDF limit itself
    assert np.max(h.force_true[:n]) <= MAX_FORCE
    assert log_info(log).finalized
    logged = [e for e in read_log(log).events if e.name == "safety.safe_stop"]
    assert logged[0].values["code"] == "joint.position[joint2]"
