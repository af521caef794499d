"""Why a home by IK fails, in numbers a user can act on: how far the nearest pose the IK found
is from the target along the task axes, and a base turn or move that would reach it (a small
search: the smallest change first).

Frames: targets and base poses in the world; the miss along the task axes (the base's, or the
world's with `task_frame: world`). Units: m, rad.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

#: base yaw turns tried (rad, about world z), smallest first
TURNS_RAD = tuple(
    s * math.radians(d) for d in (15, 30, 45, 60, 90, 120, 150, 180) for s in (1, -1)
)[:-1]
#: base moves tried (m), towards the target in the horizontal plane and along world z
MOVES_M = (0.05, 0.1, 0.2, 0.3, 0.5)


def miss_text(kin: Any, res: Any, tip_world_m: np.ndarray, approach: np.ndarray) -> str:
    """'the nearest pose found is 0.412 m away (x -0.400, z +0.100)': the nearest miss's tip
    error along the task's position axes (and its tool-axis angle off the approach)."""
    from coopgrasp.config.schema import TASK_AXES

    where, R = kin.frame_pose(res.q)
    err = np.asarray(tip_world_m, float) - where  # world
    in_task = err if kin.robot.spec.task_frame == "world" else kin.base_R.T @ err
    parts = [f"{TASK_AXES[r]} {in_task[r]:+.3f}" for r in kin.pos_rows if abs(in_task[r]) > 5e-4]
    dist = float(np.linalg.norm(in_task[kin.pos_rows]))
    text = f"the nearest pose found is {dist:.3f} m away" + (
        f" ({', '.join(parts)})" if parts else ""
    )
    if kin.rot_rows:
        tool = R @ np.asarray(kin.robot.spec.tool_axis, float)
        angle = math.degrees(math.acos(float(np.clip(tool @ approach, -1.0, 1.0))))
        text += f", its tool axis {angle:.0f} deg off the approach"
    return text


def base_that_reaches(
    kin: Any,
    tip_world_m: np.ndarray,
    approach: np.ndarray,
    obstacles: Sequence[Any] | None,
    starts: int = 8,
) -> tuple[str, Any] | None:
    """The smallest base change found (a yaw turn, or a move towards the target or up/down)
    with which a home by IK reaches the target clear of `obstacles`: (what to set, e.g.
    "base.rpy_rad: [0, 0, 3.142]", and that value), or None. Leaves `kin` as it was."""
    from coopgrasp.robots.collision import RobotCollision
    from coopgrasp.robots.kinematics import Kinematics

    rpy = np.asarray(kin._base_rpy, float)
    p0 = np.asarray(kin.base_p, float)
    towards = np.asarray(tip_world_m, float) - p0
    towards[2] = 0.0
    norm = float(np.linalg.norm(towards))
    towards = towards / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
    candidates: list[tuple[str, tuple[float, ...], tuple[float, ...]]] = []
    moves = [(f"{d:g} m towards the start", towards * d) for d in MOVES_M if d < norm - 0.05] + [
        (f"{d:g} m {'up' if d > 0 else 'down'}", np.array([0, 0, d])) for d in (0.1, -0.1, 0.2)
    ]
    for k in range(max(len(TURNS_RAD), len(moves))):
        if k < len(TURNS_RAD):
            turned = (float(rpy[0]), float(rpy[1]), float(rpy[2] + TURNS_RAD[k]))
            candidates.append(("rpy_rad", tuple(p0), turned))
        if k < len(moves):
            candidates.append(("position_m", tuple(p0 + moves[k][1]), tuple(rpy)))
    gravity = kin.model.gravity.linear.copy()
    try:
        for key, position, turned in candidates:
            robot = dataclasses.replace(kin.robot, home=kin.robot.home.copy())
            trial = Kinematics(robot, position, turned)
            collision = RobotCollision(trial, obstacles) if obstacles is not None else None
            res = trial.solve_home(tip_world_m, approach, starts=starts, collision=collision)
            if res.ok:
                value = turned if key == "rpy_rad" else position
                text = ", ".join(f"{v:.4g}" for v in value)
                return f"base.{key}: [{text}]", value
    finally:
        kin.model.gravity.linear = gravity  # the trials shared the Pinocchio model
    return None


def binding_limits(kin: Any, tip_world_m: np.ndarray, approach: np.ndarray, starts: int = 8) -> str:
    """Which joint limits keep a home by IK from the target, found by widening them: all at
    once (if that does not reach, no limit binds: the target is out of the arm's reach), then
    one joint at a time (a revolute joint to at least a full turn each way, a prismatic one by
    its range each way). Collisions are not checked here: this is about the limits."""
    from coopgrasp.robots.kinematics import Kinematics

    robot, model = kin.robot, kin.model
    names = robot.joint_names
    wide_lo, wide_hi = robot.lower.copy(), robot.upper.copy()
    for jid in range(1, model.njoints):
        j = model.joints[jid]
        if j.nq != 1 or j.idx_q >= len(wide_lo):
            continue
        i = j.idx_q
        if "Prismatic" in j.shortname() or j.shortname().startswith("JointModelP"):
            span = max(robot.upper[i] - robot.lower[i], 0.1)
            wide_lo[i], wide_hi[i] = robot.lower[i] - span, robot.upper[i] + span
        else:
            wide_lo[i], wide_hi[i] = min(robot.lower[i], -math.pi), max(robot.upper[i], math.pi)

    def reaches(joints: list[int]) -> bool:
        lo, hi = robot.lower.copy(), robot.upper.copy()
        lo[joints], hi[joints] = wide_lo[joints], wide_hi[joints]
        trial_robot = dataclasses.replace(robot, lower=lo, upper=hi, home=robot.home.copy())
        trial = Kinematics(trial_robot, tuple(kin.base_p), kin._base_rpy)
        return trial.solve_home(tip_world_m, approach, starts=starts).ok

    gravity = kin.model.gravity.linear.copy()
    try:
        widened = [
            int(i) for i in kin.act if wide_lo[i] < robot.lower[i] or wide_hi[i] > robot.upper[i]
        ]
        if not widened or not reaches(widened):
            return "no joint limit binds: the start is out of the arm's reach even without them"
        alone = [i for i in widened if reaches([i])]
    finally:
        kin.model.gravity.linear = gravity
    if not alone:
        together = ", ".join(names[i] for i in widened)
        return f"the limits of {together} bind together (widening any one alone does not reach)"
    said = [f"{names[i]}'s [{robot.lower[i]:.4g}, {robot.upper[i]:.4g}]" for i in alone]
    return (
        f"the binding limit{'s' if len(said) > 1 else ''}: {' or '.join(said)} (widening "
        f"{'any one alone' if len(said) > 1 else 'it'} reaches)"
    )
