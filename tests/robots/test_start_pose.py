"""The start pose: home by IK clear of the floor, the object, the other robots and the robot's
own links, in the declared working mode's branch; a start pose in collision reported by
`robot check` and `validate` with the links and the depth."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coopgrasp.builtins import default_registries
from coopgrasp.config.errors import ConfigError
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.robot_checks import check_reach, start_collisions
from tests.conftest import ROOT

pytest.importorskip("cmeel", reason="example-robot-data (the test extra) is not installed")
WILD = ROOT / "tests" / "data" / "wild"
ERD = "package://example-robot-data/robots"
UR5 = (
    f"urdf: {ERD}/ur_description/urdf/ur5_robot.urdf\n"
    "tool: {parent_link: tool0, xyz_m: [0, 0, 0.04], radius_m: 0.01, approach_axis: [0, 0, 1]}\n"
    "task_axes: [x, y, z, roll, pitch, yaw]\n"
)
ELBOW_UP = "working_mode: {shoulder_lift_joint: -1.0, elbow_joint: 1.8, wrist_1_joint: -0.8, wrist_2_joint: 1.57}\n"


def _experiment(tmp_path, robot_yaml: str, *drop: str, **replace: str):
    """stable_grasp_ur5 with its own robot.yaml, lines containing `drop` removed, and text
    replacements."""
    (tmp_path / "robot.yaml").write_text(robot_yaml)
    text = (WILD / "stable_grasp_ur5.yaml").read_text()
    text = text.replace("../../../robots/ur5/robot.yaml", "robot.yaml")
    text = text.replace("../../../", f"{ROOT}/")
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    text = "\n".join(ln for ln in text.splitlines() if not any(d in ln for d in drop))
    path = tmp_path / "exp.yaml"
    path.write_text(text + "\n")
    return path


def _build(path, *overrides: str):
    registries = default_registries(plugins=False)
    return build(load_experiment(path, registries, list(overrides)), registries, connect=False)


def test_the_shipped_ur5_starts_clear_and_in_its_working_mode() -> None:
    runtime = _build(WILD / "stable_grasp_ur5.yaml")
    try:
        assert start_collisions(runtime.experiment, runtime.kinematics) == [[], []]
        kin = runtime.kinematics[1]
        names = kin.robot.joint_names
        # elbow up, the forearm above the shoulder: the working mode's branch, not the floor's
        # (example-robot-data 6.0.0's home "farthest from the limits" had the forearm 250 mm
        # under the floor)
        for joint, value in kin.robot.spec.working_mode.items():
            assert abs(kin.home_q[names.index(joint)] - value) < 1.0, (joint, kin.home_q)
        forearm = kin.frame_pose(kin.home_q[kin.act], "forearm_link")[0]
        assert forearm[2] > 0.05
    finally:
        runtime.backend.close()


@pytest.mark.parametrize(
    ("mode", "elbow_sign"),
    [
        (ELBOW_UP, 1.0),
        (
            "working_mode: {shoulder_lift_joint: -2.2, elbow_joint: -1.8, wrist_1_joint: -2.0, "
            "wrist_2_joint: 1.57}\n",
            -1.0,
        ),
    ],
)
def test_working_mode_picks_the_branch_of_home(tmp_path, mode, elbow_sign) -> None:
    exp = _experiment(
        tmp_path,
        UR5 + mode,
        **{"start_position_m: [0.045, 0.25, 0.10]": "start_position_m: [0.045, 0.25, 0.3]"},
    )
    runtime = _build(exp)
    try:
        kin = runtime.kinematics[1]
        elbow = kin.home_q[kin.robot.joint_names.index("elbow_joint")]
        assert np.sign(elbow) == elbow_sign, kin.home_q
        assert start_collisions(runtime.experiment, runtime.kinematics)[1] == []
        tip = kin.fk(kin.home_q[kin.act]) + 0.01 * np.array([-1.0, 0, 0])
        np.testing.assert_allclose(tip, [0.045, 0.25, 0.3], atol=1e-6)
    finally:
        runtime.backend.close()


def test_without_working_mode_home_stays_nearest_the_declared_home(tmp_path) -> None:
    hint = "home: {shoulder_pan_joint: 3.0, shoulder_lift_joint: -2.2, elbow_joint: -1.8, wrist_1_joint: -2.0, wrist_2_joint: 1.57}\n"
    exp = _experiment(tmp_path, UR5 + hint)
    runtime = _build(exp)
    try:
        kin = runtime.kinematics[1]
        assert kin.home_q[kin.robot.joint_names.index("elbow_joint")] < 0  # the hint's branch
    finally:
        runtime.backend.close()


def test_a_start_pose_in_the_floor_is_reported_with_links_and_depth(tmp_path, cli) -> None:
    # robot.yaml's home (no start_position_m): the arm folded down through the floor
    home = "home: {shoulder_pan_joint: 3.14, shoulder_lift_joint: 0.6, elbow_joint: 0.3}\n"
    exp = _experiment(tmp_path, UR5 + ELBOW_UP + home, "start_position_m")
    runtime = _build(exp)
    try:
        found = start_collisions(runtime.experiment, runtime.kinematics)[1]
        assert found and all(p.other == "the floor" for p in found), found
        kin = runtime.kinematics[1]
        # the depth is the link's lowest point below z = 0, within the convex hull's slack
        report = check_reach(runtime)[1]
        assert not report.ok
        assert any("IN COLLISION: wrist_2_link is" in ln for ln in report.lines()), report.lines()
        low = kin.frame_pose(kin.home_q[kin.act], "tool")[0][2] - 0.01
        tool = next(p for p in found if p.link == "tool")
        assert tool.depth_m == pytest.approx(-low, abs=1e-6)
    finally:
        runtime.backend.close()
    proc = cli("robot", "check", exp)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "serial:" in proc.stdout and "start pose: IN COLLISION:" in proc.stdout
    assert "mm inside the floor" in proc.stdout
    proc = cli("validate", exp)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "error: robots.serial.base: the start pose is in collision: " in proc.stderr
    assert "mm inside the floor" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.slow  # the base search tries every turn and move: ~4 s
def test_a_start_only_reachable_through_the_floor_is_a_located_error(tmp_path) -> None:
    # the tip 2 cm above the floor, right at the base's foot: every arm pose that reaches it
    # puts the wrist into the floor or the arm into itself
    exp = _experiment(
        tmp_path,
        UR5 + ELBOW_UP,
        **{"start_position_m: [0.045, 0.25, 0.10]": "start_position_m: [0.45, 0.25, -0.05]"},
    )
    with pytest.raises(ConfigError) as err:
        _build(exp)
    text = str(err.value)
    assert "error: robots.serial.start_position_m: no home with the tip at start_position_m" in text
    assert "inside the floor" in text


def test_links_of_another_robot_and_its_own_links_count(tmp_path) -> None:
    from coopgrasp.config.load import load_robot_spec
    from coopgrasp.robots.collision import RobotCollision
    from coopgrasp.robots.kinematics import Kinematics
    from coopgrasp.robots.model import load_robot_model

    (tmp_path / "robot.yaml").write_text(UR5 + ELBOW_UP)

    def ur5(base):
        return Kinematics(load_robot_model(load_robot_spec(tmp_path / "robot.yaml").model), base)

    a, b = ur5((0.0, 0.0, 0.0)), ur5((0.05, 0.0, 0.0))  # two bases 5 cm apart
    others = RobotCollision(a).as_obstacles(a.home_q, "a")
    found = RobotCollision(b, others).penetrations(b.home_q)
    assert any(p.other.startswith("a's link '") for p in found), found
    alone = RobotCollision(ur5((2.0, 0.0, 0.0)), others)
    assert alone.penetrations(alone.kin.home_q) == []
    folded = a.home_q.copy()
    folded[a.robot.joint_names.index("elbow_joint")] = 3.1  # the forearm onto the upper arm
    found = RobotCollision(a).penetrations(folded)
    assert any(p.other.startswith("link '") for p in found), found


@pytest.mark.slow
@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    x=st.floats(-0.05, 0.25),
    z=st.floats(0.02, 0.45),
    elbow_up=st.booleans(),
)
def test_every_home_by_ik_is_clear_or_refused(tmp_path, x, z, elbow_up) -> None:
    mode = (
        ELBOW_UP
        if elbow_up
        else "working_mode: {shoulder_lift_joint: -2.2, elbow_joint: -1.8, wrist_1_joint: -2.0}\n"
    )
    exp = _experiment(
        tmp_path,
        UR5 + mode,
        **{"start_position_m: [0.045, 0.25, 0.10]": f"start_position_m: [{x!r}, 0.25, {z!r}]"},
    )
    try:
        runtime = _build(
            exp, "object.position_m=[-0.3,0.25,0.1]", "object.nominal_position_m=[-0.3,0.25,0.1]"
        )
    except ConfigError as exc:
        # refused, located at the start or (where a base nearby would reach) at the base
        text = str(exc)
        assert "start_position_m: no home" in text or "base: no home" in text, text
        return
    try:
        assert start_collisions(runtime.experiment, runtime.kinematics)[1] == []
    finally:
        runtime.backend.close()


Z1_BEHIND = f"""
name: z1_behind
duration_s: 1.0
backend: {{type: pybullet}}
object: {{position_m: [0.0, 0.25, {{z}}]}}
recording: {{enabled: false}}
robots:
  arm:
    spec: {ROOT}/robots/z1/robot.yaml
    base: {{position_m: [0.45, 0.25, 0.0]}}
    approach_axis: [-1, 0, 0]
    start_position_m: [0.045, 0.25, {{z}}]
    controller: {{type: optimal_admittance, force_ref_n: 1.0, gamma: 0.001, alpha: 0.1}}
    motion: {{type: joint_pid, bandwidth_hz: 10.0}}
    trajectory:
      type: waypoints
      points: [{{t_s: 0, at: start}}]
"""


@pytest.mark.slow  # a base search: ~10 s
def test_no_home_names_the_binding_limit_and_a_base_that_reaches(write) -> None:
    # the Z1's first joint turns +-150 deg; the block is behind its unturned base
    import re

    exp = write("exp.yaml", Z1_BEHIND.replace("{z}", "0.3"))
    with pytest.raises(ConfigError) as err:
        _build(exp)
    text = str(err.value)
    # located at the base (the fix), with line and column
    assert re.search(r"exp\.yaml:9:\d+: error: robots\.arm\.base: no home puts the tip", text)
    assert "joint1's [-2.618, 2.618]" in text and "binding limit" in text, text
    assert re.search(r"the nearest pose found is 0\.\d+ m away \(x ", text), text
    found = re.search(r"with base\.rpy_rad: \[0, 0, (-?[\d.]+)\] it reaches", text)
    assert found, text
    yaw = float(found.group(1))
    assert 0.0 < abs(yaw) <= np.pi
    # and it does: the suggested base builds, its home clear of the scene
    runtime = _build(exp, f"robots.arm.base.rpy_rad=[0,0,{yaw}]")
    try:
        assert start_collisions(runtime.experiment, runtime.kinematics) == [[]]
    finally:
        runtime.backend.close()


@pytest.mark.slow
def test_a_start_out_of_reach_of_any_base_nearby_says_so(write) -> None:
    exp = write("exp.yaml", Z1_BEHIND.replace("{z}", "0.3").replace("[0.045, 0.25", "[-2.5, 0.25"))
    with pytest.raises(ConfigError) as err:
        _build(exp)
    text = str(err.value)
    assert "error: robots.arm.start_position_m: no home puts the tip" in text, text
    assert "out of the arm's reach even without them" in text
    assert "no base turn or move of up to 0.5 m reaches it either" in text
