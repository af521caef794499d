"""Kinematics against closed forms (planar 3R, five-bar) and against pybullet."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from coopgrasp.config.load import load_robot_spec
from coopgrasp.robots.kinematics import Kinematics
from coopgrasp.robots.model import load_robot_model
from tests.conftest import ROOT


def _kin(name: str, **base) -> Kinematics:
    spec = load_robot_spec(ROOT / "robots" / name / "robot.yaml").model
    return Kinematics(load_robot_model(spec), **base)


def _joint_offsets(urdf: str) -> dict[str, np.ndarray]:
    """Joint origins read from the URDF itself (not from our code)."""
    root = ET.parse(ROOT / "robots" / urdf).getroot()
    out = {}
    for j in root.iter("joint"):
        xyz = j.find("origin").get("xyz").split()
        out[j.get("name")] = np.array([float(v) for v in xyz])
    return out


# --- planar 3R ------------------------------------------------------------------------------


def _planar_closed_form(q: np.ndarray, lengths: list[float]) -> tuple[np.ndarray, np.ndarray]:
    c = np.cumsum(q)
    x = sum(L * math.cos(a) for L, a in zip(lengths, c, strict=True))
    y = sum(L * math.sin(a) for L, a in zip(lengths, c, strict=True))
    jac = np.zeros((3, 3))
    for i in range(3):
        jac[0, i] = -sum(L * math.sin(a) for L, a in zip(lengths[i:], c[i:], strict=True))
        jac[1, i] = sum(L * math.cos(a) for L, a in zip(lengths[i:], c[i:], strict=True))
        jac[2, i] = 1.0
    return np.array([x, y, c[-1]]), jac


def test_planar_3r_fk_and_jacobian_match_the_textbook_closed_form() -> None:
    kin = _kin("planar_3r")
    off = _joint_offsets("planar_3r/planar_3r.urdf")
    lengths = [off["joint2"][0], off["joint3"][0], off["fingertip_joint"][0]]
    assert lengths == pytest.approx([0.15, 0.12, 0.07])
    rng = np.random.default_rng(0)
    lo, hi = kin.robot.lower, kin.robot.upper
    for _ in range(1000):
        q = rng.uniform(lo, hi)
        expected, jac = _planar_closed_form(q, lengths)
        p, R = kin.frame_pose(q)
        yaw = math.atan2(R[1, 0], R[0, 0])
        assert p[:2] == pytest.approx(expected[:2], abs=1e-9)
        assert math.remainder(yaw - expected[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        assert kin.jacobian(q) == pytest.approx(jac, abs=1e-9)


def test_planar_3r_jacobian_matches_pybullet() -> None:
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    kin = _kin("planar_3r")
    client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        body = client.loadURDF(str(ROOT / "robots/planar_3r/planar_3r.urdf"), useFixedBase=True)
        names = {
            client.getJointInfo(body, j)[1].decode(): j for j in range(client.getNumJoints(body))
        }
        tip = names["fingertip_joint"]  # the fingertip link's index is its parent joint's
        movable = [names[n] for n in ("joint1", "joint2", "joint3")]
        rng = np.random.default_rng(1)
        for _ in range(50):
            q = rng.uniform(kin.robot.lower, kin.robot.upper)
            for j, v in zip(movable, q, strict=True):
                client.resetJointState(body, j, v)
            lin, ang = client.calculateJacobian(
                body, tip, [0, 0, 0], q.tolist(), [0.0] * 3, [0.0] * 3
            )
            ours = kin.jacobian(q)
            assert np.array(lin)[:2] == pytest.approx(ours[:2], abs=1e-9)
            assert np.array(ang)[2] == pytest.approx(ours[2], abs=1e-9)
    finally:
        client.disconnect()


# --- five-bar ---------------------------------------------------------------------------------


def _five_bar_geometry():
    off = _joint_offsets("five_bar/five_bar.urdf")
    b1, b2 = off["left_base"][:2], off["right_base"][:2]
    l1 = off["left_elbow"][0]
    l2 = off["left_tip_joint"][0]
    return b1, b2, l1, l2


def _five_bar_fk(q1: float, q2: float, up: bool) -> np.ndarray | None:
    """Closed form: elbows A, B; the end effector is where circles of radius l2 about them meet."""
    b1, b2, l1, l2 = _five_bar_geometry()
    a = b1 + l1 * np.array([math.cos(q1), math.sin(q1)])
    b = b2 + l1 * np.array([math.cos(q2), math.sin(q2)])
    d = np.linalg.norm(b - a)
    if d > 2 * l2 or d < 1e-12:
        return None
    mid = (a + b) / 2
    h = math.sqrt(l2 * l2 - (d / 2) ** 2)
    n = np.array([-(b - a)[1], (b - a)[0]]) / d  # left normal of A->B
    return mid + (h if up else -h) * n


def _five_bar_ik(p: np.ndarray, signs: tuple[int, int]) -> tuple[float, float] | None:
    """Closed form per leg (law of cosines); `signs` pick each elbow's side (the working mode)."""
    b1, b2, l1, l2 = _five_bar_geometry()
    out = []
    for base, s in ((b1, signs[0]), (b2, signs[1])):
        v = p - base
        r = np.linalg.norm(v)
        cos_beta = (l1 * l1 + r * r - l2 * l2) / (2 * l1 * r)
        if abs(cos_beta) > 1:
            return None
        out.append(math.atan2(v[1], v[0]) + s * math.acos(cos_beta))
    return out[0], out[1]


def _working_mode_signs(kin: Kinematics) -> tuple[int, int]:
    """Elbow sides of the working mode declared in robot.yaml."""
    q = kin.robot.seed
    p = _five_bar_fk(q[0], q[2], up=True)
    best = None
    for s1 in (1, -1):
        for s2 in (1, -1):
            sol = _five_bar_ik(p, (s1, s2))
            if sol and abs(sol[0] - q[0]) < 1e-2 and abs(sol[1] - q[2]) < 1e-2:
                best = (s1, s2)
    assert best is not None
    return best


def _grid(kin: Kinematics):
    """A 9 x 9 grid around home, walked like a snake so each solve warm-starts from a neighbour."""
    home = kin.fk(kin.home_q[kin.act])
    for i, dx in enumerate(np.linspace(-0.06, 0.06, 9)):
        dys = np.linspace(-0.05, 0.05, 9)
        for dy in dys if i % 2 == 0 else dys[::-1]:
            yield home + np.array([dx, dy, 0.0])


def test_five_bar_fk_and_ik_match_the_closed_form_over_a_grid() -> None:
    kin = _kin("five_bar")
    signs = _working_mode_signs(kin)
    checked = 0
    for target in _grid(kin):
        closed = _five_bar_ik(target[:2], signs)
        res = kin.ik(target)
        if closed is None:  # out of a leg's reach: the solver must say so
            assert not res.ok and "unreachable" in res.reason
            continue
        assert res.ok, res.reason
        assert res.q == pytest.approx(np.array(closed), abs=1e-6)
        assert res.closure_residual_m < 1e-9
        fk_closed = _five_bar_fk(res.q[0], res.q[1], up=True)
        assert kin.fk(res.q)[:2] == pytest.approx(fk_closed, abs=1e-6)
        checked += 1
    assert checked >= 50


def test_five_bar_unreachable_point_is_reported_not_guessed() -> None:
    kin = _kin("five_bar")
    far = kin.fk(kin.home_q[kin.act]) + np.array([0.0, 0.5, 0.0])
    res = kin.ik(far)
    assert not res.ok
    assert "unreachable" in res.reason


def test_planar_3r_unreachable_point_is_reported() -> None:
    kin = _kin("planar_3r")
    R = kin.orientation_for(np.array([1.0, 0.0, 0.0]))
    res = kin.ik(np.array([0.6, 0.0, 0.0]), R)
    assert not res.ok and "unreachable" in res.reason


# --- both -------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["planar_3r", "five_bar"])
def test_ik_round_trip_on_1000_random_reachable_targets(name: str) -> None:
    kin = _kin(name, base_position_m=(0.3, -0.1, 0.1), base_rpy_rad=(0.0, 0.0, 0.7))
    rng = np.random.default_rng(2)
    approach = kin.base_R @ np.array([1.0, 0.0, 0.0])
    R = kin.orientation_for(approach) if kin.rot_rows else None
    q0 = kin.home_q[kin.act].copy()
    done = 0
    while done < 1000:
        # a reachable target: FK of a configuration near the last one (a robot moves smoothly)
        q_true = np.clip(
            q0 + rng.normal(scale=0.05, size=q0.size),
            kin.robot.lower[kin.act],
            kin.robot.upper[kin.act],
        )
        q_full, closure = kin.full_q(q_true)
        if closure > 1e-9:
            continue
        p, R_true = kin.frame_pose(q_true)
        target_R = kin.base_R.T @ R_true if kin.rot_rows else None
        kin.q = kin.full_q(q0)[0]  # warm start from the nearby configuration
        res = kin.ik(p, target_R)
        assert res.ok, res.reason
        assert np.linalg.norm(kin.fk(res.q) - p) < 1e-6
        q0 = res.q
        done += 1
    del R


@pytest.mark.parametrize("name", ["planar_3r", "five_bar"])
def test_tracking_ik_reusing_the_last_solve_equals_solving_afresh(name: str) -> None:
    """A control loop's IK: the target moves a little each tick and each solve starts where the
    last ended, reusing its Jacobians and its error; a twin that recomputes everything every
    tick must get the same answers. FK calls in between (the loop's other users of the same
    Kinematics) must not leave stale placements behind."""
    kin, twin = _kin(name), _kin(name)
    approach = np.array([1.0, 0.0, 0.0])
    R = kin.orientation_for(approach) if kin.rot_rows else None
    start = kin.fk(kin.home_q[kin.act])
    q = twin_q = kin.home_q[kin.act].copy()
    evaluations = {"kin": 0, "twin": 0}

    def counted(k, who):
        residual = k._residual

        def wrapper(*args):
            evaluations[who] += 1
            return residual(*args)

        k._residual = wrapper

    counted(kin, "kin")
    counted(twin, "twin")
    for k in range(400):
        # 10 um a tick along a slow curve, as X_c moves in a grasp
        s = 1e-5 * k
        target = start + np.array([s, 0.3 * s * s / 0.004, 0.0])
        res = kin.ik(target, R, q)
        twin._err_for = None  # never reuse: the error from the placements, every tick
        fresh = twin.ik(target, None if R is None else R.copy(), twin_q)
        assert res.ok and fresh.ok, (res.reason, fresh.reason)
        assert res.iterations == fresh.iterations
        assert res.q == pytest.approx(fresh.q, abs=1e-12)
        q, twin_q = res.q, fresh.q
        if k % 50 == 25:  # another caller moves the placements elsewhere, then we check
            assert np.linalg.norm(kin.fk(q) - target) < 1e-8
    # the reuse did happen: one evaluation a tick saved, but after the FK calls
    assert evaluations["kin"] <= evaluations["twin"] - 400 + 8


def test_task_axes_in_the_world_frame_on_a_turned_base(tmp_path) -> None:
    """task_frame: world: the task rows are world x and y whatever the base's yaw."""
    from coopgrasp.robots.kinematics import Kinematics
    from coopgrasp.robots.model import load_robot_model

    src = ROOT / "robots" / "planar_3r"
    (tmp_path / "robot.yaml").write_text(
        (src / "robot.yaml")
        .read_text()
        .replace("urdf: planar_3r.urdf", f"urdf: {src}/planar_3r.urdf")
        .replace("task_axes: [x, y, yaw]", "task_axes: [x, y]\ntask_frame: world")
        .replace("tool_axis: [1, 0, 0]          # the last link points into the object\n", "")
    )
    spec = load_robot_spec(tmp_path / "robot.yaml").model
    kin = Kinematics(load_robot_model(spec), (0.1, 0.2, 0.0), (0.0, 0.0, 0.7))
    q = np.array([0.5, -1.0, 0.6])
    jac = kin.jacobian(q)
    numeric = np.zeros((2, 3))
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = 1e-7
        numeric[:, j] = (kin.fk(q + dq) - kin.fk(q - dq))[:2] / 2e-7
    assert jac == pytest.approx(numeric, abs=1e-6)
    target = kin.fk(q) + np.array([0.01, -0.02, 0.0])
    res = kin.ik(target, None, q)
    assert res.ok
    assert kin.fk(res.q)[:2] == pytest.approx(target[:2], abs=1e-8)
