"""Config -> Runtime: named random streams, located build errors, capabilities asked once."""

from __future__ import annotations

import numpy as np
import pytest

from coopgrasp.config.errors import ConfigError
from coopgrasp.config.load import load_experiment
from coopgrasp.core.setup import component_rng
from coopgrasp.pipeline.build import build

BASE = """
name: b
duration_s: 1
seed: 3
backend: {{type: ideal}}
object: {{position_m: [0, 0, 0]}}
robots:
  left:
    approach_axis: [1, 0, 0]
    sensor: {{type: flexiforce_a201, noise_n: 0.05}}
    controller: {{type: optimal_admittance, gamma: 0.001}}
    trajectory: {{type: waypoints, points: [{{t_s: 0, position_m: [-0.03, 0, 0]}}]}}
{more}
"""
RIGHT = """  right:
    approach_axis: [-1, 0, 0]
    sensor: {type: flexiforce_a201, noise_n: 0.05}
    controller: {type: optimal_admittance, gamma: 0.001}
    trajectory: {type: waypoints, points: [{t_s: 0, position_m: [0.03, 0, 0]}]}
"""


def _runtime(write, registries, more: str = ""):
    path = write("b.yaml", BASE.format(more=more))
    return build(load_experiment(path, registries), registries)


def test_component_streams_are_named() -> None:
    a = component_rng(7, "left", "sensor").standard_normal(5)
    assert np.array_equal(a, component_rng(7, "left", "sensor").standard_normal(5))
    assert not np.array_equal(a, component_rng(7, "right", "sensor").standard_normal(5))
    assert not np.array_equal(a, component_rng(7, "left", "controller").standard_normal(5))
    assert not np.array_equal(a, component_rng(8, "left", "sensor").standard_normal(5))


def test_adding_a_robot_or_an_event_changes_no_other_components_noise(write, registries) -> None:
    def noise(rt) -> list[float]:
        sensor = rt.channels[0].sensor
        return [sensor.read(k * 0.001, 1.0) for k in range(200)]

    alone = noise(_runtime(write, registries))
    with_robot = noise(_runtime(write, registries, RIGHT))
    event = "events:\n  - {type: push_object, t_s: 0.5, force_n: [0.1, 0, 0], duration_s: 0.1}\n"
    with_event = noise(_runtime(write, registries, RIGHT + event))
    assert alone == with_robot == with_event


def test_an_event_naming_an_unknown_robot_is_located(write, registries) -> None:
    event = "events:\n  - {type: sensor_fault, t_s: 0.5, robot: ghost, fault: nan}\n"
    with pytest.raises(ConfigError) as err:
        _runtime(write, registries, event)
    text = str(err.value)
    assert "events[0].robot" in text and "no robot 'ghost'" in text and "b.yaml:" in text


def test_a_motion_and_backend_of_different_command_kinds_are_refused(write, registries) -> None:
    bad = BASE.format(more="").replace(
        "    trajectory:",
        "    motion: {type: joint_pid, kp: [1], kd: [0], ki: [0]}\n    trajectory:",
    )
    with pytest.raises(ConfigError) as err:
        build(load_experiment(write("c.yaml", bad), registries), registries)
    assert "robots.left.motion" in str(err.value)


def test_the_runtime_knows_its_grasp_pair_and_width(write, registries) -> None:
    rt = _runtime(write, registries, RIGHT)
    assert rt.grasp_pair == (0, 1)
    assert rt.grasp_width_m == pytest.approx(0.05)  # the default block, W along x
    assert rt.simulated and not rt.clock.wall
    rt.backend.close()
    one = _runtime(write, registries)
    assert one.grasp_pair is None and one.grasp_width_m is None


def test_the_motion_controller_owns_its_ik_warm_start(registries) -> None:
    """Nobody else's FK (a hardware backend's, the recorder's) moves the IK's starting point."""
    from tests.conftest import ROOT

    loaded = load_experiment(ROOT / "experiments" / "stable_grasp.yaml", registries)
    rt = build(loaded, registries)
    try:
        shared, motion = rt.kinematics[1], rt.channels[1].motion
        assert motion.kin is not shared and motion.kin.robot is shared.robot
        before = motion.kin.q.copy()
        shared.fk(shared.home_q[shared.act] + 0.3)  # someone else's forward kinematics
        assert np.array_equal(motion.kin.q, before)
    finally:
        rt.backend.close()
