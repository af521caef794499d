"""`coopgrasp robot info` (a robot file as tables and a picture) and `coopgrasp robot check`
(can each robot of an experiment follow its path: reach, limit and singularity margins, a start
pose clear of the object)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

# robot check's findings are made in the pipeline layer (validate reports them too)
from coopgrasp.pipeline.robot_checks import CHECK_SAMPLES, ReachReport, check_reach

__all__ = ["CHECK_SAMPLES", "ReachReport", "check_reach", "render_robot", "robot_info"]


def robot_info(model: Any) -> list[str]:
    """Lines describing a RobotModel: source, joints with limits, tool, frames, masses."""
    import pinocchio as pin

    m, spec = model.model, model.spec
    lines = [f"{spec.name or model.urdf_path.stem}: {model.urdf_path}"]
    lines.append(
        f"joints: {model.n_actuated} actuated, {len(model.locked)} locked, "
        f"{len(model.mimics)} mimic; task axes {', '.join(spec.task_axes)}"
    )
    lines.append(f"  {'joint':<30} {'lower':>9} {'upper':>9} {'effort':>8} {'velocity':>8}  role")
    names = model.joint_names
    act = set(model.actuated.tolist())
    for iq, name in enumerate(names):
        role = "actuated" if iq in act else "passive"
        lines.append(
            f"  {name:<30} {model.urdf_lower[iq]:>9.4g} {model.urdf_upper[iq]:>9.4g} "
            f"{model.effort[iq]:>8.4g} {model.velocity[iq]:>8.4g}  {role}"
        )
    for mm in model.mimics:
        lines.append(f"  {mm.follower:<30} = {mm.multiplier:g} x {mm.master} + {mm.offset:g}")
    for name, value in model.locked.items():
        lines.append(f"  {name:<30} locked at {value:g}")
    if spec.tool is not None:
        t = spec.tool
        lines.append(
            f"tool '{t.name}': a {t.radius_m * 1000:g} mm sphere on {t.parent_link} at "
            f"{list(t.xyz_m)} m, rpy {list(t.rpy_rad)}, approach axis {list(t.approach_axis)}"
        )
    else:
        lines.append(f"fingertip: frame '{spec.ee_frame}', radius {spec.tip_radius_m * 1000:g} mm")
    data = m.createData()
    total = pin.computeTotalMass(m, data)
    lines.append(f"mass: {total:.4g} kg in {m.nbodies - 1} moving bodies")
    body_frames = [f.name for f in m.frames if f.type == pin.FrameType.BODY]
    lines.append(f"links ({len(body_frames)}): {', '.join(body_frames)}")
    return lines


def render_robot(model: Any, out: Path, size: tuple[int, int] = (640, 480)) -> Path:
    """A PNG of the robot at home, rendered offscreen by pybullet's TinyRenderer."""
    import tempfile

    import matplotlib.image

    from coopgrasp.backends.pybullet import _quiet_stdout

    with _quiet_stdout():  # pybullet prints its build time on import and argv on connect
        import pybullet
        from pybullet_utils.bullet_client import BulletClient

        client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        with tempfile.NamedTemporaryFile("w", suffix=".urdf") as f:
            f.write(model.urdf_text)
            f.flush()
            with _quiet_stdout():
                body = client.loadURDF(f.name, useFixedBase=True)
        by_joint = {
            client.getJointInfo(body, j)[1].decode(): j for j in range(client.getNumJoints(body))
        }
        for iq, name in enumerate(model.joint_names):
            client.resetJointState(body, by_joint[name], float(model.home[iq]))
        for mm in model.mimics:
            q = mm.multiplier * float(model.home[mm.master_q]) + mm.offset
            client.resetJointState(body, by_joint[mm.follower], q)
        for name, value in model.locked.items():
            client.resetJointState(body, by_joint[name], float(value))
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for link in range(-1, client.getNumJoints(body)):
            a, b = client.getAABB(body, link)
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        centre, extent = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
        view = client.computeViewMatrixFromYawPitchRoll(
            centre.tolist(), max(extent, 0.05) * 1.2, 45.0, -25.0, 0.0, 2
        )
        proj = client.computeProjectionMatrixFOV(50.0, size[0] / size[1], 0.01, 20.0)
        _, _, rgba, _, _ = client.getCameraImage(
            size[0], size[1], view, proj, renderer=pybullet.ER_TINY_RENDERER
        )
        image = np.reshape(np.asarray(rgba, np.uint8), (size[1], size[0], 4))[:, :, :3]
        matplotlib.image.imsave(out, image)
    finally:
        client.disconnect()
    return out
