"""The MJCF the MuJoCo backend generates carries what robot.yaml adds to a URDF (a tool, mimic
joints, locked joints) and the experiment's object shapes (box, cylinder), each checked on
MuJoCo against the same robot in Pinocchio (the model every other part of the loop uses)."""

from __future__ import annotations

import numpy as np
import pytest

from coopgrasp.backends.mjcf import FIRST_TIP_BIT, tip_classes
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from tests.conftest import ROOT

WILD = ROOT / "tests" / "data" / "wild"
NO_LOG = "recording.enabled=false"


def _mujoco(registries, path, *overrides: str):
    loaded = load_experiment(path, registries, [NO_LOG, *overrides], backend="mujoco")
    return build(loaded, registries)


def _body_pose(backend, name: str) -> tuple[np.ndarray, np.ndarray]:
    import mujoco

    m, d = backend.model, backend.data
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
    assert b >= 0, name
    return d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()


def _actuated_q(backend, index: int) -> np.ndarray:
    return backend.read(index).q_rad.copy()


@pytest.fixture
def wild():
    pytest.importorskip("cmeel", reason="example-robot-data (the test extra) is not installed")
    return WILD


# --- the tool ----------------------------------------------------------------------------------


@pytest.mark.parametrize("robot", ["ur5", "panda", "finger_edu"])
def test_tool_is_a_sphere_body_where_pinocchio_puts_its_frame(registries, wild, robot) -> None:
    """robot.yaml's tool (a sphere fixed to a link of a public URDF): in MuJoCo a body with a
    collision sphere of the tool's radius, at the tool frame's pose in Pinocchio (position and
    orientation, at home), touching nothing but its own pad of the block."""
    import mujoco

    runtime = _mujoco(registries, wild / f"stable_grasp_{robot}.yaml", "duration_s=0.2")
    try:
        backend, kin = runtime.backend, runtime.kinematics[1]
        tool = kin.robot.spec.tool
        pos, rot = _body_pose(backend, f"serial/{tool.name}")
        p_pin, r_pin = kin.frame_pose(kin.home_q[kin.act], tool.name)
        assert np.allclose(pos, p_pin, atol=1e-9), (pos, p_pin)
        assert np.allclose(rot, r_pin, atol=1e-9)
        m = backend.model
        (geom,) = (
            g
            for g in range(m.ngeom)
            if m.geom_bodyid[g]
            == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"serial/{tool.name}")
            and m.geom_contype[g]
        )
        assert m.geom_type[geom] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert m.geom_size[geom][0] == pytest.approx(tool.radius_m)
        assert (m.geom_contype[geom], m.geom_conaffinity[geom]) == tip_classes(1)[0]
        # a motor on every actuated joint (robot.yaml names none: every free joint), read in
        # Pinocchio's order
        assert m.nu == 2 + kin.n_actuated == 2 + len(kin.robot.actuated_names)
        assert np.array_equal(backend.read(1).q_rad, kin.home_q[kin.act])
        # the reading: the sphere's leading point, as in Pinocchio
        lead = p_pin + tool.radius_m * runtime.channels[1].approach
        assert np.allclose(backend.read(1).ee_position_m, lead, atol=1e-9)
    finally:
        runtime.backend.close()


# --- mimic joints ------------------------------------------------------------------------------


def test_mimic_joint_is_an_equality_and_the_finger_moves_as_in_pinocchio(registries, wild) -> None:
    """The Panda's right finger follows the left (URDF <mimic>): a MuJoCo joint equality with
    the multiplier and offset. Opening the master finger by torque moves the follower with it,
    and the right finger (which carries the tool) is where Pinocchio's mimic model puts it for
    the master's coordinate as MuJoCo reads it."""
    import mujoco

    runtime = _mujoco(registries, wild / "stable_grasp_panda.yaml", "duration_s=0.2")
    try:
        backend, kin = runtime.backend, runtime.kinematics[1]
        m, d = backend.model, backend.data
        joint = mujoco.mjtObj.mjOBJ_JOINT
        follower = mujoco.mj_name2id(m, joint, "serial/panda_finger_joint2")
        master = mujoco.mj_name2id(m, joint, "serial/panda_finger_joint1")
        (eq,) = (e for e in range(m.neq) if m.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT)
        assert (m.eq_obj1id[eq], m.eq_obj2id[eq]) == (follower, master)
        assert np.allclose(m.eq_data[eq][:5], [0.0, 1.0, 0.0, 0.0, 0.0])  # q2 = 1 * q1 + 0
        qf, qm = m.jnt_qposadr[follower], m.jnt_qposadr[master]
        assert d.qpos[qf] == pytest.approx(d.qpos[qm], abs=1e-12)  # at home already
        torque = np.zeros(kin.n_actuated)
        torque[-1] = 5.0  # open the master finger (N)
        gaps, moved = [], []
        for _ in range(200):
            backend.command(1, kin.gravity_torque(backend.read(1).q_rad) + torque)
            backend.step()
            gaps.append(d.qpos[qf] - d.qpos[qm])
            moved.append(d.qpos[qm])
        assert np.ptp(moved) > 1e-3  # the master moved ...
        assert np.abs(gaps).max() < 1e-4  # ... and the follower with it, the same step
        pos, rot = _body_pose(backend, "serial/panda_rightfinger")
        p_pin, r_pin = kin.frame_pose(_actuated_q(backend, 1), "panda_rightfinger")
        assert np.allclose(pos, p_pin, atol=2e-5), pos - p_pin
        assert np.allclose(rot, r_pin, atol=1e-4)
    finally:
        runtime.backend.close()


@pytest.mark.slow
def test_panda_holds_the_block_with_its_mimic_finger(registries, wild) -> None:
    """stable_grasp with the Panda, whose tool sits on the mimic finger: on MuJoCo the grasp
    forms and holds the free block at F_r once its support is gone, the finger pair still
    bound by the equality under the load (the master carries the motor, the follower the
    contact)."""
    import mujoco

    from coopgrasp.analysis.metrics import compute_metrics
    from coopgrasp.pipeline.runner import run

    runtime = _mujoco(
        registries,
        wild / "stable_grasp_panda.yaml",
        "duration_s=14",
        "events=[{type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}]",
    )
    result = run(runtime)
    assert result.status == "completed", result.error
    h = runtime.history
    m = compute_metrics(h, result.events, runtime.grasp_width_m)
    assert m.grasp_held and m.slip_m < 0.005
    assert np.all(np.abs(h.force[h.count - 500 : h.count] - 1.0) < 0.05)
    assert h.force_true[h.count - 1, 1] > 0.5  # the tool on the follower finger presses
    model, data = runtime.backend.model, runtime.backend.data
    joint = mujoco.mjtObj.mjOBJ_JOINT
    qf = model.jnt_qposadr[mujoco.mj_name2id(model, joint, "serial/panda_finger_joint2")]
    qm = model.jnt_qposadr[mujoco.mj_name2id(model, joint, "serial/panda_finger_joint1")]
    assert abs(data.qpos[qf] - data.qpos[qm]) < 1e-4


# --- locked joints -----------------------------------------------------------------------------


def _z1_locked(write, value: float):
    """The Z1's robot.yaml with its gripper locked at `value` (rad) instead of closed."""
    spec = (ROOT / "robots" / "z1" / "robot.yaml").read_text()
    spec = spec.replace(
        "locked_joints: {jointGripper: 0.0}", f"locked_joints: {{jointGripper: {value}}}"
    )
    assert f"jointGripper: {value}" in spec
    return write("z1.yaml", spec)


def test_locked_joint_is_welded_at_its_value_as_in_pinocchio(registries, wild, write) -> None:
    """The Z1's gripper locked open at -0.6 rad: no joint in MuJoCo, the jaw welded to the
    stator where Pinocchio's reduced model has it, and it stays there while the arm moves."""
    import mujoco

    z1 = _z1_locked(write, -0.6)
    runtime = _mujoco(  # the Z1 in the UR5's place, at its zero pose (no grasp needed here)
        registries,
        wild / "stable_grasp_ur5.yaml",
        "duration_s=0.5",
        f"robots.serial.spec=!include {z1}",
        "robots.serial.start_position_m=null",
        "robots.serial.trajectory={type: waypoints, points: [{t_s: 0, at: start}]}",
        "events=[]",
    )
    try:
        backend, kin = runtime.backend, runtime.kinematics[1]
        m = backend.model
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "serial/jointGripper") == -1
        assert m.nu == 2 + 6  # the five-bar's two motors and the arm's six, none on the gripper
        push = np.array([3.0, 0.0, 0.0, 2.0, 2.0, 2.0])  # N*m, over the joints' 1 N*m friction
        for ticks in (0, 300):
            for _ in range(ticks):  # gravity held, the base and wrist turned
                backend.command(1, kin.gravity_torque(backend.read(1).q_rad) + push)
                backend.step()
            q = _actuated_q(backend, 1)
            pos, rot = _body_pose(backend, "serial/gripperMover")
            p_pin, r_pin = kin.frame_pose(q, "gripperMover")
            assert np.allclose(pos, p_pin, atol=1e-9), (ticks, pos - p_pin)
            assert np.allclose(rot, r_pin, atol=1e-9)
        assert np.ptp(q - kin.home_q[kin.act]) > 1e-3  # the arm did move
        # the lock is the value's, not the URDF's zero: the jaw is turned against the stator
        stator = _body_pose(backend, "serial/gripperStator")[1]
        turned = np.arccos(np.clip((np.trace(stator.T @ rot) - 1) / 2, -1, 1))
        assert turned == pytest.approx(0.6, abs=1e-9)
    finally:
        runtime.backend.close()


# --- the object's shapes ---------------------------------------------------------------------


def test_cylinder_object_has_a_cylinder_core_and_one_pad_per_finger(registries) -> None:
    """three_finger's cylinder (three approaches 120 degrees apart): a cylinder core of its
    radius and height, and per finger a pad of the same cylinder on a slide along that finger's
    approach, which only that finger's tip touches."""
    import mujoco

    runtime = _mujoco(registries, ROOT / "experiments" / "three_finger.yaml", "duration_s=0.1")
    try:
        backend = runtime.backend
        m = backend.model
        core = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "object/core")
        assert m.geom_type[core] == mujoco.mjtGeom.mjGEOM_CYLINDER
        assert np.allclose(m.geom_size[core][:2], [0.025, 0.03])
        for i, ch in enumerate(runtime.channels):
            geom = backend._pad_geoms[i]
            assert m.geom_type[geom] == mujoco.mjtGeom.mjGEOM_CYLINDER
            assert np.allclose(m.geom_size[geom][:2], [0.025, 0.03])
            joint = backend._pad_joints[i]
            assert np.allclose(m.jnt_axis[joint], -ch.approach)  # the pad gives with the finger
            assert m.jnt_stiffness[joint] == pytest.approx(800.0)
            bit = 1 << (FIRST_TIP_BIT + i)
            assert m.geom_conaffinity[geom] == bit
            for g in backend.robots[i].tip_geoms:
                assert m.geom_contype[g] == bit
        # pads collide with their own tip only: no tip's bit is in another pad's affinity
        bits = [m.geom_conaffinity[g] for g in backend._pad_geoms]
        assert len(set(bits)) == 3
    finally:
        runtime.backend.close()


def test_a_locked_joints_child_frame_is_origin_then_the_joint_motion() -> None:
    """The welded child of a locked joint: URDF origin (xyz, rpy), then the motion by the value
    about / along the axis (revolute: a rotation, prismatic: a translation in the origin's
    frame), as Pinocchio's joint placement composes them."""
    import mujoco
    import pinocchio as pin

    from coopgrasp.backends.mjcf import _moved, rpy_to_matrix

    xyz, rpy = np.array([0.1, -0.2, 0.3]), np.array([0.3, -0.5, 1.1])
    axis = np.array([1.0, 2.0, -0.5])
    u = axis / np.linalg.norm(axis)
    origin = pin.SE3(rpy_to_matrix(rpy), xyz)
    for kind, value, motion in (
        ("revolute", 0.7, pin.SE3(pin.AngleAxis(0.7, u).matrix(), np.zeros(3))),
        ("prismatic", 0.04, pin.SE3(np.eye(3), 0.04 * u)),
    ):
        pos, quat = _moved(xyz, rpy, kind, axis, value)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat)
        expect = origin * motion
        assert np.allclose(pos, expect.translation, atol=1e-12), kind
        assert np.allclose(rot.reshape(3, 3), expect.rotation, atol=1e-12), kind
