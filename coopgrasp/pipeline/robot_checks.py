"""Can each robot of a built experiment do what it is asked: every sample of its trajectory
reachable within the joint limits, the margins to the limits and to singularity along it, and a
start pose clear of the floor, the support, the object, the other robots and its own links.

`coopgrasp robot check` prints the report; `coopgrasp validate` turns it into located errors
(a path that cannot be followed, a start in collision) and warnings (near a singularity)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import BaseModel

from coopgrasp.config.errors import dotted

#: samples of each trajectory checked (evenly over the run)
CHECK_SAMPLES = 200
#: the task Jacobian's smallest singular value below which a path is "near a singularity":
#: the joint speed per unit of task speed exceeds 1000 (m/s or rad/s per m/s)
SINGULAR_WARN = 1e-3


@dataclass
class ReachReport:
    """One robot's path, checked: every sample reachable, the margins along it, the start."""

    robot: str
    samples: int
    unreachable: list[float]  # times (s) whose X_d the IK cannot reach within the limits
    limit_margin: float  # smallest distance of a joint to its limit along the path (rad or m)
    limit_joint: str  # ... which joint
    min_singular: float  # smallest singular value of the task Jacobian along the path
    start_contacts: list[str]  # links (other than the tool) touching the object at the start
    start_collisions: list[Any] = field(default_factory=list)  # Penetrations at the start
    first_miss: str = ""  # why the first unreachable sample is (IK's words, limits that bind)

    def lines(self) -> list[str]:
        """The report as text."""
        ok = (
            "every sample reachable"
            if not self.unreachable
            else (
                f"UNREACHABLE at {len(self.unreachable)} of {self.samples} samples "
                f"(first t = {self.unreachable[0]:.3f} s: {self.first_miss})"
            )
        )
        out = [
            f"{self.robot}: {ok}",
            f"  margin to the joint limits: {self.limit_margin:.4g} ({self.limit_joint})",
            f"  singularity: smallest singular value of the task Jacobian {self.min_singular:.4g}",
        ]
        if self.start_collisions:
            from coopgrasp.robots.collision import describe

            out.append(f"  start pose: IN COLLISION: {describe(self.start_collisions, 5)}")
        elif self.start_contacts:
            out.append(f"  start pose: TOUCHES the object with {', '.join(self.start_contacts)}")
        else:
            out.append("  start pose: clear of the scene and of its own links")
        return out

    @property
    def ok(self) -> bool:
        """Reachable everywhere and clear of everything at the start."""
        return not self.unreachable and not self.start_contacts and not self.start_collisions


def start_collisions(exp: Any, kinematics: list[Any]) -> list[list[Any]]:
    """Per robot (in the experiment's order; [] for a point end effector): what its start pose
    (home) overlaps, deepest first: the scene (floor, support, object but for the tip), the
    other robots at their homes, its own links (pairs apart in the working mode)."""
    from coopgrasp.robots.collision import RobotCollision, scene_obstacles

    names = list(exp.robots)
    scene = scene_obstacles(exp)
    robots = {
        n: RobotCollision(k) if k is not None else None
        for n, k in zip(names, kinematics, strict=True)
    }
    out = []
    for name, kin in zip(names, kinematics, strict=True):
        if kin is None:
            out.append([])
            continue
        others = list(scene)
        for other, rc in robots.items():
            if other != name and rc is not None:
                others += rc.as_obstacles(rc.kin.home_q, other)
        out.append(RobotCollision(kin, others).penetrations(kin.home_q))
    return out


def check_reach(runtime: Any, samples: int = CHECK_SAMPLES) -> list[ReachReport]:
    """Each robot's trajectory sampled over the run: IK reach within the limits, the margins to
    the limits and to singularity, its start pose's collisions, and what touches the object at
    the start by the backend's own contacts (one 1-tick step with zero torque lets it find
    them; the runtime is not reset afterwards)."""
    from coopgrasp.core.protocols import ReportsLinkContacts

    exp, backend = runtime.experiment, runtime.backend
    contacts: list[list[str]] = [[] for _ in runtime.channels]
    if isinstance(backend, ReportsLinkContacts):
        for i in range(len(runtime.channels)):
            backend.command(i, np.zeros(backend.read(i).q_rad.size))
        backend.step()
        contacts = [
            [c.link for c in backend.link_contacts(i)] for i in range(len(runtime.channels))
        ]
    collisions = start_collisions(exp, runtime.kinematics)
    reports = []
    times = np.linspace(0.0, exp.duration_s, samples)
    for i, (ch, kin) in enumerate(zip(runtime.channels, runtime.kinematics, strict=True)):
        if kin is None:
            continue
        solver = kin.solver()
        R = solver.orientation_for(ch.approach) if solver.rot_rows else None
        offset = kin.robot.spec.tip_radius_m * ch.approach
        lower, upper = kin.robot.urdf_lower[kin.act], kin.robot.urdf_upper[kin.act]
        names = kin.robot.actuated_names
        bad, margin, joint, sing, miss = [], np.inf, "", np.inf, ""
        q = kin.home_q[kin.act].copy()
        x = np.zeros(3)
        for t in times:
            ch.trajectory.position(float(t), x)
            res = solver.ik(x - offset, R, q)
            if not res.ok:
                if not bad:
                    miss = f"X_d = {np.round(x, 4).tolist()} m, {solver.limits_text(res.q)}"
                bad.append(float(t))
                continue
            q = res.q
            d = np.minimum(q - lower, upper - q)
            j = int(np.argmin(d))
            if d[j] < margin:
                margin, joint = float(d[j]), names[j]
            sing = min(sing, float(np.linalg.svd(solver.jacobian(q), compute_uv=False)[-1]))
        reports.append(
            ReachReport(
                ch.name, len(times), bad, margin, joint, sing, contacts[i], collisions[i], miss
            )
        )
    return reports


def reach_problems(loaded: Any, reports: list[ReachReport]) -> tuple[list[Any], list[str]]:
    """`validate`'s words for robot check's findings: located Problems (a trajectory sample
    out of reach, a start pose in collision or touching the object with a link other than the
    tip) and warning lines (a path near a singularity)."""
    exp = loaded.model
    errors, warnings = [], []
    for r in reports:
        path = ("robots", r.robot)
        if r.unreachable:
            errors.append(
                loaded.problem(
                    (*path, "trajectory"),
                    f"X_d is out of reach at {len(r.unreachable)} of {r.samples} samples over "
                    f"the run (first t = {r.unreachable[0]:.3f} s: {r.first_miss}); the run "
                    "would hold, then safe-stop: move the base or the path (coopgrasp robot "
                    "check shows the margins)",
                )
            )
        start = (*path, "start_position_m")
        if exp.robots[r.robot].start_position_m is None:
            start = (*path, "base")
        if r.start_collisions:
            from coopgrasp.robots.collision import describe

            errors.append(
                loaded.problem(
                    start,
                    f"the start pose is in collision: {describe(r.start_collisions, 5)}; the "
                    "run would start with links inside each other: move the start or the "
                    "base, or give working_mode joint angles of a pose that is clear",
                )
            )
        elif r.start_contacts:
            errors.append(
                loaded.problem(
                    start,
                    f"the start pose touches the object with {', '.join(r.start_contacts)} "
                    "(not the tip, so the force sensor does not see it): move the start or "
                    "the tool",
                )
            )
        if not r.unreachable and r.min_singular < SINGULAR_WARN:
            loc = loaded.problem((*path, "trajectory"), "").location
            warnings.append(
                f"{loc}: warning: {dotted((*path, 'trajectory'))}: the path comes near a "
                f"singularity (smallest singular value of the task Jacobian "
                f"{r.min_singular:.3g} < {SINGULAR_WARN:g}): joint speeds there are large"
            )
    return errors, warnings


#: a coordinate in a metre field above this (m) looks like millimetres
MILLIMETRES_LOOK_M = 5.0


def millimetre_warnings(loaded: Any) -> list[str]:
    """A warning for every value of a metre field (`*_m`) above MILLIMETRES_LOOK_M in size:
    probably millimetres (a base 250 m away is an IK that never reaches)."""
    out: list[str] = []

    def walk(value: Any, path: tuple[str | int, ...]) -> None:
        if isinstance(value, BaseModel):  # a config model: its fields
            for name, v in value:
                walk(v, (*path, name))
            return
        if isinstance(value, dict):
            for k, v in value.items():
                walk(v, (*path, k))
            return
        if isinstance(value, list | tuple) and value and not _is_number(value[0]):
            for i, v in enumerate(value):
                walk(v, (*path, i))
            return
        name = str(path[-1]) if path and isinstance(path[-1], str) else ""
        if not name.endswith("_m") or name.endswith("_per_m"):
            return
        numbers = value if isinstance(value, list | tuple) else [value]
        big = [v for v in numbers if _is_number(v) and abs(v) > MILLIMETRES_LOOK_M]
        if big:
            loc = loaded.problem(path, "").location
            out.append(
                f"{loc}: warning: {dotted(path)}: {big[0]:g} m is more than "
                f"{MILLIMETRES_LOOK_M:g} m: millimetres in a metre field? (write "
                f"{big[0] / 1000:g} for {big[0]:g} mm)"
            )

    walk(loaded.model, ())
    return out


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def hidden_tip_warnings(loaded: Any, runtime: Any) -> list[str]:
    """A warning for every robot whose fingertip's leading point lies inside another link of
    the same joint (e.g. a tool sphere inside the flange): that link meets the object first."""
    from coopgrasp.robots.collision import RobotCollision

    out = []
    for name, kin in zip(loaded.model.robots, runtime.kinematics, strict=True):
        if kin is None:
            continue
        links = RobotCollision(kin).hidden_tip(kin.home_q)
        if links:
            spec = kin.robot.spec
            where = ("robots", name, "spec", "tool" if spec.tool is not None else "ee_frame")
            loc = loaded.problem(where, "").location
            who, verb = ("those links", "meet") if len(links) > 1 else ("it", "meets")
            out.append(
                f"{loc}: warning: {dotted(where)}: the fingertip's leading point is inside "
                f"{', '.join(repr(n) for n in links)}: {who}, not the tip, {verb} the object "
                "first and the force sensor sees nothing (contact.unsensed in the run); move "
                "the tool out"
            )
    return out


def robot_findings(loaded: Any, runtime: Any) -> tuple[list[Any], list[str]]:
    """`validate`'s robot checks of a built experiment: the located Problems (a robot that
    cannot follow its path or starts in collision) and the warning lines (near a singularity,
    millimetres in a metre field, a fingertip hidden in its parent link)."""
    errors, warnings = reach_problems(loaded, check_reach(runtime))
    return errors, millimetre_warnings(loaded) + warnings + hidden_tip_warnings(loaded, runtime)
