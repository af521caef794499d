"""Public robot descriptions (example-robot-data), unmodified, by robot.yaml alone: the tool,
mimic and locked joints, package:// search, located errors, and the acceptance runs (slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coopgrasp.config.load import load_experiment, load_robot_spec
from coopgrasp.core.errors import BuildError
from coopgrasp.robots.model import load_robot_model
from tests.conftest import ROOT

pytest.importorskip("cmeel", reason="example-robot-data (the test extra) is not installed")
WILD = ROOT / "tests" / "data" / "wild"
ERD = "package://example-robot-data/robots"


def _spec(name: str):
    return load_robot_spec(ROOT / "robots" / name / "robot.yaml").model


def test_ur5_tool_is_a_frame_in_pinocchio_and_a_sphere_link_in_pybullet() -> None:
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    rm = load_robot_model(_spec("ur5"))
    assert rm.model.frames[rm.ee_frame].name == "tool"
    assert rm.joint_names[:2] == ["shoulder_pan_joint", "shoulder_lift_joint"]
    assert "<transmission" in rm.urdf_text and ".dae" in rm.urdf_text  # as published
    assert "package://" not in rm.urdf_text  # every mesh found
    client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        path = ROOT / "tests" / "data" / "wild"
        import tempfile

        with tempfile.NamedTemporaryFile("w", suffix=".urdf", dir=path.parent) as f:
            f.write(rm.urdf_text)
            f.flush()
            body = client.loadURDF(f.name, useFixedBase=True)
        links = {
            client.getJointInfo(body, j)[12].decode(): j for j in range(client.getNumJoints(body))
        }
        shapes = client.getCollisionShapeData(body, links["tool"])
        assert shapes and shapes[0][2] == pybullet.GEOM_SPHERE
        assert shapes[0][3][0] == pytest.approx(0.01)
    finally:
        client.disconnect()


def test_panda_mimic_joint_follows_in_pinocchio_and_pybullet() -> None:
    from coopgrasp.builtins import default_registries
    from coopgrasp.pipeline.build import build

    registries = default_registries()
    runtime = build(load_experiment(WILD / "stable_grasp_panda.yaml", registries), registries)
    try:
        rm = runtime.kinematics[1].robot
        assert [m.follower for m in rm.mimics] == ["panda_finger_joint2"]
        assert "panda_finger_joint2" not in rm.joint_names  # no coordinate of its own
        backend = runtime.backend
        r = backend.robots[1]
        follower, master = r.mimics[0][0], r.mimics[0][1]
        torque = np.zeros(rm.n_actuated)
        torque[-1] = 5.0  # open the master finger
        qs = []
        for _ in range(200):
            backend.command(1, runtime.kinematics[1].gravity_torque(backend.read(1).q_rad) + torque)
            backend.step()
            qm, qf = (s[0] for s in backend.client.getJointStates(r.body, [master, follower]))
            qs.append((qm, qf))
        qs = np.array(qs)
        assert np.ptp(qs[:, 0]) > 1e-3  # the master moved ...
        # ... and the follower with it: a tick behind while the finger slides (driven from the
        # master's last state), exactly once it rests
        assert np.abs(qs[:, 1] - qs[:, 0]).max() < 3e-3
        assert abs(qs[-1, 1] - qs[-1, 0]) < 1e-6
        # Pinocchio: the right finger (the follower's link) moves with the master's coordinate
        kin = runtime.kinematics[1]
        q = kin.home_q[kin.act].copy()
        p0 = kin.frame_pose(q, "panda_rightfinger")[0]
        q[-1] += 0.005
        p1 = kin.frame_pose(q, "panda_rightfinger")[0]
        assert np.linalg.norm(p1 - p0) == pytest.approx(0.005, rel=1e-6)
    finally:
        runtime.backend.close()


def test_locked_joint_leaves_the_model() -> None:
    rm = load_robot_model(_spec("z1"))
    assert "jointGripper" not in rm.joint_names and rm.model.nq == 6
    assert rm.locked == {"jointGripper": 0.0}


def _robot(write, body: str):
    return write("robot.yaml", body)


@pytest.mark.parametrize(
    ("body", "where", "says"),
    [
        (
            "urdf: package://no_such_description/urdf/arm.urdf\ntool: {parent_link: tool0}\n",
            "urdf",
            "none of the package roots searched",
        ),
        (
            f"urdf: {ERD}/ur_description/urdf/ur5_robot.urdf\ntool: {{parent_link: tool9}}\n",
            "tool.parent_link",
            "did you mean 'tool0'",
        ),
        (
            f"urdf: {ERD}/ur_description/urdf/ur5_robot.urdf\nee_frame: flange\n",
            "ee_frame",
            "is not in",
        ),
        (
            f"urdf: {ERD}/ur_description/urdf/ur5_robot.urdf\ntool: {{parent_link: tool0}}\n"
            "home: {elbow_joint: 4.0}\n",
            "home.elbow_joint",
            "outside joint 'elbow_joint''s limits",
        ),
        (
            f"urdf: {ERD}/ur_description/urdf/ur5_robot.urdf\ntool: {{parent_link: tool0}}\n"
            "locked_joints: {elbow: 0.0}\n",
            "locked_joints.elbow",
            "did you mean 'elbow_joint'",
        ),
        (
            f"urdf: {ERD}/panda_description/urdf/panda.urdf\n"
            "tool: {parent_link: panda_rightfinger}\n"
            "actuated_joints: [panda_joint1, panda_finger_joint2]\n",
            "actuated_joints[1]",
            "mimic joint",
        ),
    ],
)
def test_robot_file_mistakes_are_located_errors(write, cli, body, where, says) -> None:
    path = _robot(write, body)
    proc = cli("validate", path)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert f"error: {where}:" in proc.stderr and says in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr


def test_missing_package_names_uri_and_roots(tmp_path) -> None:
    spec = load_robot_spec(_robot_file(tmp_path)).model
    with pytest.raises(BuildError) as err:
        load_robot_model(spec)
    assert "package://no_such_description/urdf/arm.urdf" in err.value.message
    assert str(tmp_path / "pkgs") in err.value.message


def _robot_file(tmp_path):
    (tmp_path / "pkgs").mkdir()
    p = tmp_path / "robot.yaml"
    p.write_text(
        "urdf: package://no_such_description/urdf/arm.urdf\npackage_dirs: [pkgs]\n"
        "tool: {parent_link: tool0}\n"
    )
    return p


@pytest.mark.slow
def test_gain_count_and_unreachable_start_are_located(write, cli) -> None:
    text = (WILD / "stable_grasp_ur5.yaml").read_text().replace("../../../", str(ROOT) + "/")
    bad_gains = text.replace(
        "motion: {type: joint_pid, bandwidth_hz: 10.0, damping_ratio: 1.0}",
        "motion: {type: joint_pid, kp: [1, 2, 3], kd: [1, 2, 3], ki: [0, 0, 0]}",
    )
    proc = cli("validate", write("gains.yaml", bad_gains))
    assert proc.returncode == 2 and "give 6 gains" in proc.stderr, proc.stderr
    assert "shoulder_pan_joint" in proc.stderr
    far = text.replace("start_position_m: [0.045, 0.25, 0.10]", "start_position_m: [-2, 0.25, 0.1]")
    proc = cli("validate", write("far.yaml", far))
    assert proc.returncode == 2 and "start_position_m: no home" in proc.stderr, proc.stderr


def test_gains_from_bandwidth_follow_the_inertia() -> None:
    from coopgrasp.control.pid import model_gains

    kp, kd, ki = model_gains(np.array([2.0, 0.5]), 10.0, 0.7, 0.0)
    w = 2 * np.pi * 10
    assert kp == pytest.approx([2 * w * w, 0.5 * w * w])
    assert kd == pytest.approx([2 * 0.7 * w * 2, 2 * 0.7 * w * 0.5])
    assert not ki.any()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5", "panda", "finger_edu"])
def test_public_robot_holds_the_block_through_the_push(name, cli, tmp_path) -> None:
    log = tmp_path / f"{name}.mcap"
    proc = cli("run", WILD / f"stable_grasp_{name}.yaml", "-o", log, "-q")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    from coopgrasp.recording.reader import read_log

    data = read_log(log)
    t = data.t_ns * 1e-9
    i = data.robot_names.index("serial")
    before = (t > 20.0) & (t < 24.0)
    after = (t > 30.0) & (t < 40.0)
    for window in (before, after):
        f = data.force[window, i]
        assert np.all(np.abs(f - 1.0) < 0.05), (f.min(), f.max())
    proc = cli("report", log, "-o", tmp_path / "report")
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((tmp_path / "report" / "metrics.json").read_text())
    assert metrics["slip_m"] < 0.005 and metrics["grasp_held"], metrics
    proc = cli("replay", log, "--save", tmp_path / "run.rrd")
    assert proc.returncode == 0 and (tmp_path / "run.rrd").stat().st_size > 0, proc.stderr


def _ur5_experiment(write, robot_yaml: str, **replace: str):
    """stable_grasp_ur5 with its own robot.yaml (written next to it) and text replacements."""
    write("robot.yaml", robot_yaml)
    text = (WILD / "stable_grasp_ur5.yaml").read_text().replace("../../../", str(ROOT) + "/")
    text = text.replace(f"{ROOT}/robots/ur5/robot.yaml", "robot.yaml")
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    return write("exp.yaml", text)


UR5 = f"urdf: {ERD}/ur_description/urdf/ur5_robot.urdf\ntask_axes: [x, y, z, roll, pitch, yaw]\n"
UR5 += "working_mode: {shoulder_lift_joint: -1.0, elbow_joint: 1.8, wrist_1_joint: -0.8}\n"


def test_ee_link_without_collision_is_refused(write, cli) -> None:
    exp = _ur5_experiment(write, UR5 + "ee_frame: tool0\ntool_axis: [0, 0, 1]\n")
    proc = cli("validate", exp)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "spec.ee_frame: link 'tool0'" in proc.stderr and "no collision shape" in proc.stderr
    assert "declare a tool" in proc.stderr


@pytest.mark.slow
def test_a_link_other_than_the_tool_touching_is_an_unsensed_contact_event(write, cli) -> None:
    # the sphere sits inside the flange: the wrist's own shape meets the block first
    robot = UR5 + "tool: {parent_link: tool0, xyz_m: [0, 0, -0.01], radius_m: 0.005}\n"
    exp = _ur5_experiment(write, robot, **{"duration_s: 40.0": "duration_s: 4.0"})
    proc = cli("run", exp, "--set", "recording.enabled=false")
    out = proc.stdout + proc.stderr
    assert out.count("contact.unsensed serial's link 'wrist_3_link' touches the object") == 1, out
    # and the run says why the robot "never touched"
    assert "serial never touched the object: the admittance law" in out
    assert "; serial's wrist_3_link did touch it, unsensed" in out


def test_robot_info_lists_joints_and_renders_a_picture(cli, tmp_path) -> None:
    png = tmp_path / "panda.png"
    proc = cli("robot", "info", ROOT / "robots" / "panda" / "robot.yaml", "--image", png)
    assert proc.returncode == 0, proc.stderr
    assert "panda_finger_joint2            = 1 x panda_finger_joint1 + 0" in proc.stdout
    assert "tool 'tool': a 10 mm sphere on panda_rightfinger" in proc.stdout
    import matplotlib.image

    image = matplotlib.image.imread(png)
    assert image.shape[:2] == (480, 640)
    assert image[..., :3].std() > 0.01  # not a blank frame: the robot is in it


@pytest.mark.slow
def test_robot_check_reports_reach_margins_and_start_contact(write, cli) -> None:
    proc = cli("robot", "check", WILD / "stable_grasp_ur5.yaml")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "serial: every sample reachable" in proc.stdout
    assert "margin to the joint limits:" in proc.stdout and "singular value" in proc.stdout
    # a pinch 40 cm beyond the UR5's reach
    robot = UR5 + "tool: {parent_link: tool0, xyz_m: [0, 0, 0.04], radius_m: 0.01}\n"
    far = _ur5_experiment(
        write, robot, **{"position_m: [0.021, 0.25, 0.10]": "position_m: [-0.8, 0.25, 0.10]"}
    )
    proc = cli("robot", "check", far)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "serial: UNREACHABLE at" in proc.stdout
    # a start with the wrist in the block (the tool inside the flange): no home by IK is clear
    # of it, a located error before anything runs
    robot = UR5 + "tool: {parent_link: tool0, xyz_m: [0, 0, -0.01], radius_m: 0.005}\n"
    inside = _ur5_experiment(
        write,
        robot,
        **{"start_position_m: [0.045, 0.25, 0.10]": "start_position_m: [0.02, 0.25, 0.10]"},
    )
    proc = cli("robot", "check", inside)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert (
        "error: robots.serial.start_position_m: no home with the tip at start_position_m"
        in proc.stderr
    )
    assert "wrist_3_link is" in proc.stderr and "mm inside the object" in proc.stderr


@pytest.mark.slow
def test_meshes_travel_with_the_log(cli, tmp_path) -> None:
    from coopgrasp.recording.reader import read_log
    from coopgrasp.replay.rerun import mesh_asset
    from coopgrasp.robots.meshes import visual_meshes

    log = tmp_path / "run" / "ur5.mcap"
    proc = cli("run", WILD / "stable_grasp_ur5.yaml", "--set", "duration_s=2.5", "-o", log, "-q")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    moved = tmp_path / "elsewhere" / "ur5.mcap"
    moved.parent.mkdir()
    log.rename(moved)
    data = read_log(moved)
    urdf = data.attachments["serial.urdf"].decode()
    meshes = visual_meshes(urdf)
    assert any(p.suffix == ".dae" for p in meshes)  # the UR5's visuals are Collada
    for path in meshes:
        name = data.attachments[f"meshes/index/{path}"].decode()
        assert name.endswith(".stl")  # converted: Rerun reads no Collada
        # on a machine without the source files, replay draws the mesh from the log
        gone = {k.replace(str(path), f"/nowhere{path}"): v for k, v in data.attachments.items()}
        contents, media = mesh_asset(f"/nowhere{path}", gone)
        assert contents == data.attachments[name] and media == "model/stl"
        assert contents[80:84] != b"\0\0\0\0"  # a binary STL with triangles
    proc = cli("replay", moved, "--save", tmp_path / "elsewhere" / "run.rrd")
    assert proc.returncode == 0, proc.stderr


@pytest.mark.slow
def test_robots_colliding_is_an_event(write, cli) -> None:
    write("robot.yaml", UR5 + "tool: {parent_link: tool0, xyz_m: [0, 0, 0.04], radius_m: 0.01}\n")

    def arm(side: int) -> str:
        return f"""
  arm_{"ab"[side < 0]}:
    spec: robot.yaml
    base: {{position_m: [{0.45 * side}, 0.25, 0.0], rpy_rad: [0, 0, {1.5708 * (1 - side)}]}}
    approach_axis: [{-side}, 0, 0]
    start_position_m: [{0.12 * side}, 0.55, 0.3]
    controller: {{type: optimal_admittance, force_ref_n: 1.0, gamma: 0.001, alpha: 0.1}}
    motion: {{type: joint_pid, bandwidth_hz: 10.0}}
    trajectory:
      type: waypoints
      points: [{{t_s: 0, at: start}}, {{t_s: 1.0, position_m: [{-0.03 * side}, 0.55, 0.3]}}]
"""

    exp = write(
        "exp.yaml",
        f"""name: arms_meet
duration_s: 1.5
backend: {{type: pybullet}}
object: {{position_m: [0.0, 0.25, 0.1]}}
recording: {{enabled: false}}
robots:{arm(1)}{arm(-1)}""",
    )
    proc = cli("run", exp)
    out = proc.stdout + proc.stderr
    assert "contact.robots arm_a's link 'tool' and arm_b's link 'tool' collide" in out, out


def test_self_collision_is_found_beyond_what_touches_at_home() -> None:
    from coopgrasp.builtins import default_registries
    from coopgrasp.pipeline.build import build

    registries = default_registries()
    runtime = build(load_experiment(WILD / "stable_grasp_ur5.yaml", registries), registries)
    try:
        backend = runtime.backend
        assert backend.self_contacts(1) == []  # at home: nothing beyond the design's overlaps
        r = backend.robots[1]
        joints = {backend.client.getJointInfo(r.body, j)[1].decode(): j for j in r.joints}
        backend.client.resetJointState(r.body, joints["elbow_joint"], 3.1)  # folded onto itself
        backend.client.performCollisionDetection()
        found = backend.self_contacts(1)
        assert found, "the folded elbow's links overlap"
        assert all(isinstance(a, str) and isinstance(b, str) and d > 0 for a, b, d in found)
    finally:
        runtime.backend.close()


def test_the_log_tf_moves_the_mimic_finger_with_its_master() -> None:
    from collections import defaultdict

    from coopgrasp.recording.recorder import RobotLog
    from coopgrasp.recording.tf import RobotTf

    spec = _spec("panda")
    rm = load_robot_model(spec)
    tf = RobotTf(RobotLog("panda", rm.actuated_names, spec, (0, 0, 0), (0, 0, 0)), rm.urdf_text)
    children = [c for _, c in tf.movable]
    k = children.index("panda_rightfinger")  # the mimic joint's child link
    cols: dict[str, list[float]] = defaultdict(list)
    q = np.zeros(rm.n_actuated)
    q[3], q[5] = -1.5, 1.5  # inside the limits
    for finger in (0.01, 0.03):
        q[-1] = finger
        tf.columns(q, 0, cols)
    y = cols[f"transforms.{k}.transform.translation.y"]
    assert y[1] - y[0] == pytest.approx(-0.02, abs=1e-9)  # multiplier 1 along -y of the hand
