"""The pybullet backend: the paper's robots and block in rigid-body physics.

- DIRECT mode through a `BulletClient` (no global connection), fixed time step, gravity.
- Each robot is its URDF at its base pose; closed chains are closed with point-to-point
  constraints from robot.yaml; the actuated joints are torque-driven, the passive ones free.
- The block is a box whose contact stiffness and damping are set on the block only. Bullet
  combines two bodies' contact stiffnesses like springs in series; a body that sets none counts
  as rigid, so the fingertip-block contact has exactly the experiment's `stiffness_n_per_m`
  (checked in a test by pressing a fingertip in by a known depth).
- The measured "true" force is the sum of normal contact forces between a fingertip link and
  the block (compressive by construction).
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coopgrasp.backends.steps import steps_per_tick
from coopgrasp.config.components import PybulletBackendConfig
from coopgrasp.config.schema import CylinderShape
from coopgrasp.core.commands import CommandKind
from coopgrasp.core.errors import BuildError
from coopgrasp.core.records import ContactForces, LinkContact, RobotReading
from coopgrasp.core.setup import BackendSetup


def _flush_c_stdout() -> None:
    import ctypes

    with contextlib.suppress(Exception):
        ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def _quiet_stdout():
    """pybullet prints its build time and argv on import and connect (C stdout and stderr);
    keep the CLI's output clean."""
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no stdout or stderr at all
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), 1)
        os.dup2(devnull.fileno(), 2)
        try:
            yield
        finally:
            _flush_c_stdout()  # what pybullet buffered goes to /dev/null, not to the terminal
            for fd, target in zip(saved, (1, 2), strict=True):
                os.dup2(fd, target)
                os.close(fd)


#: Prefix of the folders the URDFs are written to for pybullet: <tmp>/coopgrasp-urdf-<pid>-XXXX
URDF_DIR_PREFIX = "coopgrasp-urdf-"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale_urdf_dirs(tmp: Path | None = None) -> list[Path]:
    """Remove the URDF folders of processes that are gone (a SIGKILL during a build leaves
    one); returns the removed folders. Folders of live processes, of other users, or not named
    <prefix><pid>-... are left alone."""
    import shutil

    base = Path(tmp or tempfile.gettempdir())
    removed = []
    for folder in base.glob(f"{URDF_DIR_PREFIX}*"):
        pid_text = folder.name[len(URDF_DIR_PREFIX) :].partition("-")[0]
        if not pid_text.isdigit() or _alive(int(pid_text)):
            continue
        with contextlib.suppress(OSError):
            if folder.is_dir() and not folder.is_symlink() and folder.stat().st_uid == os.getuid():
                shutil.rmtree(folder)
                removed.append(folder)
    return removed


@dataclass
class _Robot:
    body: int  # pybullet body id
    joints: list[int]  # pybullet indices of the actuated joints, in spec order
    tip_link: int  # link index of the ee frame
    tip_offset: np.ndarray  # from the tip link's origin to its contact point (world, m)
    effort: np.ndarray  # torque limits of the actuated joints
    reading: RobotReading
    torque: np.ndarray  # last applied torques
    # mimic followers: (follower joint, master joint, multiplier, offset), driven every tick
    mimics: list[tuple[int, int, float, float]] = field(default_factory=list)
    # link pairs that may collide: neither adjacent nor already touching at home
    self_pairs: list[tuple[int, int]] = field(default_factory=list)


class PybulletBackend:
    """Robots and object in pybullet, stepped at the control rate."""

    command_kind = CommandKind.JOINT_TORQUE

    def __init__(self, config: PybulletBackendConfig, setup: BackendSetup) -> None:
        with _quiet_stdout():
            import pybullet
            from pybullet_utils.bullet_client import BulletClient

        self.p = pybullet
        self.config = config
        self.steps_per_tick = steps_per_tick(setup.dt_s, config.time_step_s)
        self.setup = setup
        with _quiet_stdout():
            self.client = BulletClient(connection_mode=pybullet.DIRECT)
        remove_stale_urdf_dirs()
        # the URDFs pybullet loads from files: named by this pid, and gone once loaded (pybullet
        # parses them in loadURDF), so a SIGKILL during the build leaves at most this folder,
        # which the next backend's remove_stale_urdf_dirs removes
        self._tmp = tempfile.TemporaryDirectory(prefix=f"{URDF_DIR_PREFIX}{os.getpid()}-")
        self._closed = False
        self.robots: list[_Robot] = []
        try:
            self._build()
        finally:
            self._tmp.cleanup()
        # The hot path calls pybullet directly with this client's id: BulletClient's attribute
        # lookup costs ~3 us a call, 10+ calls a tick. Still no global connection.
        cid = self.client._client
        self._step_sim = functools.partial(pybullet.stepSimulation, physicsClientId=cid)
        self._joint_states = functools.partial(pybullet.getJointStates, physicsClientId=cid)
        self._link_state = functools.partial(pybullet.getLinkState, physicsClientId=cid)
        self._contacts = functools.partial(pybullet.getContactPoints, physicsClientId=cid)
        self._base_pose = functools.partial(
            pybullet.getBasePositionAndOrientation, physicsClientId=cid
        )
        self._motors = functools.partial(pybullet.setJointMotorControlArray, physicsClientId=cid)
        self._push = functools.partial(pybullet.applyExternalForce, physicsClientId=cid)

    # --- construction -----------------------------------------------------------------------

    def _build(self) -> None:
        c, p, cfg = self.client, self.p, self.config
        c.resetSimulation()
        c.setTimeStep(cfg.time_step_s)
        c.setGravity(*cfg.gravity_m_s2)
        c.setPhysicsEngineParameter(
            numSubSteps=cfg.substeps if cfg.substeps > 1 else 0,
            numSolverIterations=cfg.solver_iterations,
        )
        exp = self.setup.experiment
        obj = exp.object
        if cfg.floor:
            plane = c.createCollisionShape(p.GEOM_PLANE)
            self.floor = c.createMultiBody(0, plane)
        half = np.asarray(obj.shape.half_extents_m())
        self.object_start = np.asarray(obj.position_m, float)
        if isinstance(obj.shape, CylinderShape):  # pybullet's cylinder axis is its z: upright
            geometry = {"radius": obj.shape.radius_m}
            shape = c.createCollisionShape(p.GEOM_CYLINDER, height=obj.shape.height_m, **geometry)
            visual = c.createVisualShape(
                p.GEOM_CYLINDER,
                length=obj.shape.height_m,
                rgbaColor=[0.9, 0.9, 0.85, 1],
                **geometry,
            )
        else:
            shape = c.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist())
            visual = c.createVisualShape(
                p.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=[0.9, 0.9, 0.85, 1]
            )
        mass = 0.0 if cfg.object_fixed else obj.mass_kg  # pybullet: mass 0 is a static body
        self.object = c.createMultiBody(mass, shape, visual, self.object_start.tolist())
        c.changeDynamics(self.object, -1, lateralFriction=obj.friction)
        self._set_contact(obj.stiffness_n_per_m)
        self.support = None
        if cfg.support:
            top = self.object_start[2] - half[2]
            if top <= 0:
                raise BuildError(
                    ("object", "position_m"),
                    "the object must be above the floor (z > half its height)",
                )
            sh = [half[0] * 0.6, half[1] * 0.6, top / 2]
            s_shape = c.createCollisionShape(p.GEOM_BOX, halfExtents=sh)
            s_vis = c.createVisualShape(p.GEOM_BOX, halfExtents=sh, rgbaColor=[0.4, 0.3, 0.2, 1])
            pos = [self.object_start[0], self.object_start[1], top / 2]
            self.support = c.createMultiBody(0, s_shape, s_vis, pos)
            c.changeDynamics(self.support, -1, lateralFriction=cfg.support_friction)
        for r in self.setup.robots:
            self.robots.append(self._load_robot(r))
        self._tips = [(r.body, r.tip_link) for r in self.robots]

    def _set_contact(self, stiffness: float) -> None:
        damping = max(self.setup.experiment.object.damping_n_s_per_m, 1e-6)
        self.client.changeDynamics(
            self.object, -1, contactStiffness=stiffness, contactDamping=damping
        )

    def _load_robot(self, r) -> _Robot:
        c, p = self.client, self.p
        kin = r.kinematics
        if kin is None:
            raise BuildError(
                (*r.path, "spec"), "the pybullet backend needs a robot spec (spec: robot.yaml)"
            )
        model = kin.robot
        urdf = Path(self._tmp.name) / f"{r.name}.urdf"
        urdf.write_text(model.urdf_text)
        quat = c.getQuaternionFromEuler(list(r.entry.base.rpy_rad))
        try:
            with _quiet_stdout():
                body = c.loadURDF(
                    str(urdf),
                    list(r.entry.base.position_m),
                    quat,
                    useFixedBase=True,
                    flags=p.URDF_USE_INERTIA_FROM_FILE,
                )
        except p.error:
            raise BuildError(
                (*r.path, "spec", "urdf"),
                f"pybullet cannot load {model.urdf_path} (its meshes resolved to files that "
                "exist): check that every mesh is STL, OBJ or Collada",
            ) from None
        by_joint = {}
        by_link = {}
        for j in range(c.getNumJoints(body)):
            info = c.getJointInfo(body, j)
            by_joint[info[1].decode()] = j
            by_link[info[12].decode()] = j
        movable = [
            j for j in range(c.getNumJoints(body)) if c.getJointInfo(body, j)[2] != p.JOINT_FIXED
        ]
        # free every joint from pybullet's default velocity motors, then set the home pose
        c.setJointMotorControlArray(body, movable, p.VELOCITY_CONTROL, forces=[0.0] * len(movable))
        names = model.joint_names
        q_home = kin.home_q
        for i, name in enumerate(names):
            c.resetJointState(body, by_joint[name], float(q_home[i]))
        # locked joints are held at their value by a stiff position motor
        for name, value in model.locked.items():
            c.resetJointState(body, by_joint[name], float(value))
            c.setJointMotorControl2(
                body, by_joint[name], p.POSITION_CONTROL, targetPosition=float(value), force=1e4
            )
        mimics = []
        for m in model.mimics:
            master = float(q_home[m.master_q])
            c.resetJointState(body, by_joint[m.follower], m.multiplier * master + m.offset)
            mimics.append((by_joint[m.follower], by_joint[m.master], m.multiplier, m.offset))
        spec = model.spec

        def link(frame: str, where: tuple) -> int:
            if frame in by_link:
                return by_link[frame]
            if frame in by_joint:  # a joint frame: the child link of that joint
                return by_joint[frame]
            raise BuildError(where, f"frame '{frame}' is not a link of the URDF in pybullet")

        for i, lc in enumerate(spec.loop_closures):
            la = link(lc.frame_a, (*r.path, "spec", "loop_closures", i, "frame_a"))
            lb = link(lc.frame_b, (*r.path, "spec", "loop_closures", i, "frame_b"))
            sa = c.getLinkState(body, la, computeForwardKinematics=True)
            sb = c.getLinkState(body, lb, computeForwardKinematics=True)
            pa, pb = np.array(sa[4]), np.array(sb[4])
            rb = np.array(c.getMatrixFromQuaternion(sb[5])).reshape(3, 3)
            child_pivot = rb.T @ (pa - pb)  # where frame_a sits, seen from frame_b
            cid = c.createConstraint(
                body, la, body, lb, p.JOINT_POINT2POINT, [0, 0, 0], [0, 0, 0], child_pivot.tolist()
            )
            c.changeConstraint(cid, maxForce=1e4)
        tip = link(spec.ee_frame, (*r.path, "spec", "ee_frame"))
        if not c.getCollisionShapeData(body, tip):
            raise BuildError(
                (*r.path, "spec", "ee_frame"),
                f"link '{c.getJointInfo(body, tip)[12].decode()}' (of frame '{spec.ee_frame}') "
                "has no collision shape, so nothing it touches is sensed: declare a tool "
                "(tool: {parent_link: ..., xyz_m: ..., radius_m: ...}) instead",
            )
        joints = [by_joint[n] for n in model.actuated_names]
        c.changeDynamics(
            body,
            tip,
            lateralFriction=self.config.fingertip_friction,
            spinningFriction=self.config.fingertip_spin_friction,
            rollingFriction=self.config.fingertip_roll_friction,
        )
        n = len(joints)
        return _Robot(
            body=body,
            joints=joints,
            tip_link=tip,
            tip_offset=spec.tip_radius_m * np.asarray(r.entry.approach_axis, float),
            effort=model.effort[model.actuated].copy(),
            reading=RobotReading.empty(n),
            torque=np.zeros(n),
            mimics=mimics,
            self_pairs=self._self_pairs(body),
        )

    def _self_pairs(self, body: int) -> list[tuple[int, int]]:
        """Link pairs of one robot to watch for self-collision: both with a collision shape,
        not parent and child, not touching at home (a URDF's neighbours often overlap)."""
        c = self.client
        links = [j for j in range(-1, c.getNumJoints(body)) if c.getCollisionShapeData(body, j)]
        parent = {j: c.getJointInfo(body, j)[16] for j in range(c.getNumJoints(body))}
        pairs = []
        for k, a in enumerate(links):
            for b in links[k + 1 :]:
                if parent.get(b) == a or parent.get(a) == b:
                    continue
                if c.getClosestPoints(body, body, 0.0, a, b):
                    continue  # overlapping at home: part of the design, not a collision
                pairs.append((a, b))
        return pairs

    # --- the Backend protocol ---------------------------------------------------------------

    def reset(self) -> None:
        """Everything at its initial state (robots at home, object on its support)."""
        self.external = np.zeros(3)
        self._pushing = False
        self._object_pos = self.object_start.copy()
        self._object_quat: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)
        self._ticks = 0
        for r in self.robots:
            r.torque[:] = 0.0
        self._refresh()

    def _refresh(self) -> None:
        pos, self._object_quat = self._base_pose(self.object)
        self._object_pos[:] = pos
        # one query for every contact of the block; each fingertip's is summed out of it (the
        # list is kept for the capabilities that read more of it, on demand)
        force = dict.fromkeys(self._tips, 0.0)
        self._last_contacts = contacts = self._contacts(self.object)
        for cp in contacts:
            tip = (cp[2], cp[4])  # (body, link) of the other body
            if tip in force:
                force[tip] += cp[9]  # normal force, >= 0
        for r in self.robots:
            states = self._joint_states(r.body, r.joints)
            rd = r.reading
            rd.q_rad[:] = [s[0] for s in states]
            rd.dq_rad_s[:] = [s[1] for s in states]
            rd.tau_nm[:] = r.torque
            rd.ee_position_m[:] = self._link_state(
                r.body, r.tip_link, computeForwardKinematics=True
            )[4]
            rd.ee_position_m += r.tip_offset
            rd.force_true_n = force[r.body, r.tip_link]

    def read(self, index: int) -> RobotReading:
        """The reading of robot `index`."""
        return self.robots[index].reading

    def command(self, index: int, cmd: np.ndarray) -> None:
        """Actuated joint torques (N*m), clipped to the URDF effort limits."""
        r = self.robots[index]
        np.minimum(np.maximum(cmd, -r.effort, out=r.torque), r.effort, out=r.torque)

    def step(self) -> None:
        """Apply torques and external forces, advance one control period, refresh readings.

        The tick's torques act over the whole period, as a motor drive holds them: pybullet's
        TORQUE_CONTROL (like an external force) acts for one stepSimulation only, so both are
        set again before every physics step (with one step per tick, as by default, once)."""
        torque_control = self.p.TORQUE_CONTROL
        torques = [r.torque.tolist() for r in self.robots]
        push = self._pushing
        for _ in range(self.steps_per_tick):
            for r, tau in zip(self.robots, torques, strict=True):
                self._motors(r.body, r.joints, torque_control, forces=tau)
                if r.mimics:
                    self._drive_mimics(r)
            if push:
                self._push(
                    self.object,
                    -1,
                    self.external.tolist(),
                    self._object_pos.tolist(),
                    self.p.WORLD_FRAME,
                )
            self._step_sim()
        self._ticks += 1
        self._refresh()

    def _drive_mimics(self, r: _Robot) -> None:
        """Each mimic follower to multiplier x master + offset, by a stiff position motor
        (pybullet ignores <mimic>)."""
        masters = self._joint_states(r.body, [m for _, m, _, _ in r.mimics])
        for (follower, _, mult, off), (q, dq, *_) in zip(r.mimics, masters, strict=True):
            self.client.setJointMotorControl2(
                r.body,
                follower,
                self.p.POSITION_CONTROL,
                targetPosition=mult * q + off,
                targetVelocity=mult * dq,
                force=1e4,
            )

    def object_position(self) -> np.ndarray:
        """The object's true centre (world, m)."""
        return self._object_pos

    # --- capabilities ---------------------------------------------------------------------

    def simulated_time_s(self) -> float:
        """Simulated time since reset (s)."""
        return self._ticks * self.setup.dt_s

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The block's centre (world, m) and orientation (quaternion x, y, z, w)."""
        return self._object_pos.copy(), np.asarray(self._object_quat, float)

    def true_contact(self, index: int) -> ContactForces:
        """Robot `index`'s fingertip contact with the block: normal and friction force (N)."""
        r = self.robots[index]
        body, tip = r.body, r.tip_link
        normal = tx = ty = tz = 0.0
        for cp in self._last_contacts:  # plain floats: the loop asks this every tick
            if cp[2] == body and cp[4] == tip:
                normal += cp[9]
                f1, d1, f2, d2 = cp[10], cp[11], cp[12], cp[13]
                tx += f1 * d1[0] + f2 * d2[0]
                ty += f1 * d1[1] + f2 * d2[1]
                tz += f1 * d1[2] + f2 * d2[2]
        return ContactForces(normal, math.sqrt(tx * tx + ty * ty + tz * tz))

    def link_contacts(self, index: int) -> list[LinkContact]:
        """Contacts of robot `index`'s links other than its fingertip with the block."""
        r = self.robots[index]
        by_link: dict[int, float] = {}
        for cp in self._last_contacts:
            if cp[2] == r.body and cp[4] != r.tip_link:
                by_link[cp[4]] = by_link.get(cp[4], 0.0) + cp[9]
        return [
            LinkContact(self._link_name(r.body, link), f) for link, f in sorted(by_link.items())
        ]

    def robot_contacts(self) -> list[tuple[int, str, int, str, float]]:
        """Contacts between the robots now (from the last step): (robot a, link, robot b,
        link, normal force N)."""
        out = []
        for a in range(len(self.robots)):
            for b in range(a + 1, len(self.robots)):
                ba, bb = self.robots[a].body, self.robots[b].body
                for cp in self._contacts(ba, bb):
                    out.append(
                        (a, self._link_name(ba, cp[3]), b, self._link_name(bb, cp[4]), cp[9])
                    )
        return out

    def self_contacts(self, index: int) -> list[tuple[str, str, float]]:
        """Robot `index`'s link pairs (not touching at home) that touch now: (link, link,
        penetration m)."""
        r, c = self.robots[index], self.client
        out = []
        for a, b in r.self_pairs:
            points = c.getClosestPoints(r.body, r.body, 0.0, a, b)
            if points:
                depth = -min(p[8] for p in points)
                out.append((self._link_name(r.body, a), self._link_name(r.body, b), depth))
        return out

    def _link_name(self, body: int, link: int) -> str:
        if link < 0:
            return self.client.getBodyInfo(body)[0].decode()
        return self.client.getJointInfo(body, link)[12].decode()

    def add_object_force(self, force_n: np.ndarray) -> None:
        """Add a force on the object's centre (world, N) until removed."""
        self.external = self.external + np.asarray(force_n, float)
        self._pushing = bool(self.external.any())

    def withdraw_support(self) -> None:
        """Remove the support under the object."""
        if self.support is not None:
            self.client.removeBody(self.support)
            self.support = None

    def set_object_stiffness(self, stiffness_n_per_m: float) -> None:
        """Change the block's contact stiffness (N/m)."""
        self._set_contact(stiffness_n_per_m)

    def set_object_friction(self, friction: float) -> None:
        """Change the block's friction coefficient."""
        self.client.changeDynamics(self.object, -1, lateralFriction=friction)

    def displace_object(self, offset_m: np.ndarray) -> None:
        """Teleport the block by offset_m (world, m), at rest: the grasp loses it."""
        pos, orn = self.client.getBasePositionAndOrientation(self.object)
        new = (np.asarray(pos) + np.asarray(offset_m, float)).tolist()
        self.client.resetBasePositionAndOrientation(self.object, new, orn)
        self.client.resetBaseVelocity(self.object, [0, 0, 0], [0, 0, 0])
        self._refresh()

    def close(self) -> None:
        """Disconnect; safe to call twice."""
        if not self._closed:
            self._closed = True
            with contextlib.suppress(Exception):
                self.client.disconnect()
