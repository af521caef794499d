"""The MuJoCo backend: the experiment's robots and block in MuJoCo, from the same files.

- The scene is MJCF generated from each robot's URDF + robot.yaml and the experiment's object
  (coopgrasp/backends/mjcf.py): torque motors on the actuated joints (URDF effort limits),
  passive joints free, loop closures as `connect` equalities, the block on its support.
- Contact stiffness in N/m: a MuJoCo contact's `solref` stiffness acts per unit of the
  contact's effective mass, which in a two-finger grasp depends on both robots and the block.
  So the block's compliance is modelled explicitly: each face a finger presses is a pad on a
  slide joint whose spring is K_o (N/m, joint `stiffness`) and damping the object's (N*s/m);
  the fingertip-pad contact is near-rigid (time constant of two steps, impedance 0.99-0.999).
  Force over penetration (fingertip against the block's face) is K_o to the contact's own
  give (~1 %), whatever the masses (tests/backends/test_mujoco.py checks it in the grasp).
- Friction: elliptic cones, `impratio` 10 and 10 no-slip iterations by default. MuJoCo's
  friction is a soft constraint too: below the friction limit it still yields a creep velocity
  proportional to the force; with MuJoCo's defaults (impratio 1, no no-slip) the block slips
  10.8 mm in 22 s of stable_grasp, with impratio 10 alone 1.1 mm, with both 0.01 mm. The pad's
  own friction (geom priority) is the object's `friction`: the experiment's coefficient.
- The true force of a robot is the net contact force between its fingertip and the block (a
  MuJoCo contact sensor, computed in C), projected on the sensor axis (the approach direction,
  compressive positive); its true contact (normal and friction force) comes from a second
  contact sensor that lists the fingertip's contacts one by one, in their own frames.
- The torques are held for the whole control period (every physics step of a tick), as a
  motor drive holds its last command: `mj_step2`, then `mj_step` for the further steps, then
  `mj_step1`, so a tick is at most three calls into MuJoCo.
- Readings are views into arrays of all robots, refreshed by a few numpy calls a tick.
"""

from __future__ import annotations

import math

import numpy as np

from coopgrasp.backends.mjcf import TIP_CONTACT_SLOTS, Scene, scene_xml
from coopgrasp.backends.steps import steps_per_tick
from coopgrasp.config.components import MujocoBackendConfig
from coopgrasp.core.commands import CommandKind
from coopgrasp.core.errors import BuildError
from coopgrasp.core.records import ContactForces, RobotReading
from coopgrasp.core.setup import BackendSetup

#: name of the generated scene among the log's attachments
MJCF_ATTACHMENT = "scene.mjcf.xml"
_XYZW = np.array([1, 2, 3, 0])  # MuJoCo's quaternion (w, x, y, z) -> (x, y, z, w)


class _Robot:
    """Index arrays of one robot in the compiled model, and its preallocated reading."""

    def __init__(self, m, names, setup, home_q: np.ndarray) -> None:
        import mujoco

        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names.actuated]
        self.qadr = np.array([m.jnt_qposadr[j] for j in jid], dtype=int)
        self.dadr = np.array([m.jnt_dofadr[j] for j in jid], dtype=int)
        self.motors = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in names.motors],
            dtype=int,
        )
        every = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names.joints]
        self.home_adr = np.array([m.jnt_qposadr[j] for j in every], dtype=int)
        self.home_q = np.asarray(home_q, float).copy()  # Pinocchio q order = names.joints order
        # mimic followers: (follower qpos address, master qpos address, multiplier, offset)
        self.mimics = [
            (
                int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f)]),
                int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, master)]),
                mult,
                offset,
            )
            for f, master, mult, offset in names.mimics
        ]
        self.ee_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, names.ee_body)
        self.tip_geoms = frozenset(
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in names.tip_geoms
        )
        sensor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, names.force_sensor)
        self.force_adr = int(m.sensor_adr[sensor])
        sensor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, names.contact_sensor)
        self.contacts_adr = int(m.sensor_adr[sensor])
        self.approach = np.asarray(setup.entry.approach_axis, float)
        self.tip_offset = setup.entry.spec.tip_radius_m * self.approach
        self.effort = names.effort.copy()
        self.reading = RobotReading.empty(len(jid))  # replaced by views (_shared_readings)
        self.torque = np.zeros(len(jid))  # the last applied torques (N*m), likewise


class MujocoBackend:
    """Robots and object in MuJoCo, stepped at the control rate."""

    command_kind = CommandKind.JOINT_TORQUE

    def __init__(self, config: MujocoBackendConfig, setup: BackendSetup) -> None:
        import mujoco

        self._mj = mujoco
        self.config = config
        self.setup = setup
        self.steps_per_tick = steps_per_tick(setup.dt_s, config.time_step_s)
        for r in setup.robots:
            if r.kinematics is None:
                raise BuildError(
                    (*r.path, "spec"), "the mujoco backend needs a robot spec (spec: robot.yaml)"
                )
        from coopgrasp.robots.meshes import mesh_for_mujoco

        self.scene: Scene = scene_xml(setup, config, mesh_for_mujoco)
        try:
            self.model = mujoco.MjModel.from_xml_string(self.scene.xml)
        except ValueError as exc:  # MuJoCo's compiler names the element; keep it on one line
            raise BuildError(
                ("backend", "type"), f"MuJoCo cannot compile the scene: {exc}"
            ) from None
        self.data = mujoco.MjData(self.model)
        self._bad_qacc = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC]
        #: files for the log, beside the URDFs: the generated scene
        self.attachments = {MJCF_ATTACHMENT: self.scene.xml.encode()}
        m = self.model

        def ident(kind, name: str) -> int:
            return mujoco.mj_name2id(m, kind, name)

        self.robots = [
            _Robot(m, names, s, s.kinematics.home_q)
            for names, s in zip(self.scene.robots, setup.robots, strict=True)
        ]
        self._shared_readings()
        self.object_body = ident(mujoco.mjtObj.mjOBJ_BODY, self.scene.object_body)
        self.object_start = np.asarray(setup.experiment.object.position_m, float)
        j = ident(mujoco.mjtObj.mjOBJ_JOINT, self.scene.object_joint)
        self._obj_qadr = int(m.jnt_qposadr[j]) if j >= 0 else -1
        self._obj_dadr = int(m.jnt_dofadr[j]) if j >= 0 else -1
        pad_joints = [ident(mujoco.mjtObj.mjOBJ_JOINT, jn) for jn, _ in self.scene.pads]
        self._pad_joints = np.array(pad_joints, dtype=int)
        self._pad_qadr = np.array([m.jnt_qposadr[j] for j in pad_joints], dtype=int)
        self._pad_dadr = np.array([m.jnt_dofadr[j] for j in pad_joints], dtype=int)
        self._pad_geoms = np.array(
            [ident(mujoco.mjtObj.mjOBJ_GEOM, g) for _, g in self.scene.pads], dtype=int
        )
        self._core_geom = ident(mujoco.mjtObj.mjOBJ_GEOM, "object/core")
        self._support = (
            ident(mujoco.mjtObj.mjOBJ_GEOM, self.scene.support_geom)
            if self.scene.support_geom
            else -1
        )
        # the model parameters events change, as built (reset restores them): (live, copy)
        self._initial = [
            (array, array.copy())
            for array in (
                m.jnt_stiffness,
                m.geom_friction,
                m.geom_contype,
                m.geom_conaffinity,
                m.geom_rgba,
            )
        ]
        # views into MjData (its buffers never move): no binding lookups on the hot path
        d = self.data
        self._qpos, self._qvel, self._xpos, self._xquat = d.qpos, d.qvel, d.xpos, d.xquat
        if not np.array_equal(self._motors_all, np.arange(m.nu)):  # built robot by robot
            raise RuntimeError("the scene's motors are not in the robots' command order")
        self._ctrl = d.ctrl  # so the torques are copied in, not scattered
        self._sensordata = d.sensordata
        self._obj_pos = np.zeros(3)
        self._obj_quat = np.zeros(4)
        self.external = np.zeros(3)
        self._ticks = 0
        self._closed = False

    def _shared_readings(self) -> None:
        """Every robot's reading and torque as views into arrays of all robots, so a refresh
        is a handful of numpy calls whatever the number of robots (each costs ~1 us)."""
        robots = self.robots
        sizes = [len(r.qadr) for r in robots]
        cuts = np.cumsum([0, *sizes])
        self._qadr_all = np.concatenate([r.qadr for r in robots])
        self._dadr_all = np.concatenate([r.dadr for r in robots])
        self._ee_bodies = np.array([r.ee_body for r in robots], dtype=int)
        self._tip_offsets = np.array([r.tip_offset for r in robots])
        self._approaches = np.array([r.approach for r in robots])
        self._force_idx = np.array([r.force_adr + k for r in robots for k in range(3)], dtype=int)
        width = TIP_CONTACT_SLOTS * 9
        self._contacts_idx = np.array(
            [r.contacts_adr + k for r in robots for k in range(width)], dtype=int
        )
        self._contacts_buf = np.zeros(len(robots) * width)
        self._contacts: list[ContactForces] | None = None  # this tick's, once asked
        self._motors_all = np.concatenate([r.motors for r in robots])
        n = int(cuts[-1])
        self._q_all, self._dq_all = np.zeros(n), np.zeros(n)
        self._tau_all, self._torque_all = np.zeros(n), np.zeros(n)
        self._ee_all = np.zeros((len(robots), 3))
        self._ee_tmp = np.zeros((len(robots), 3))
        self._f_tmp = np.zeros(3 * len(robots))
        for i, r in enumerate(robots):
            part = slice(cuts[i], cuts[i + 1])
            r.torque = self._torque_all[part]
            r.reading = RobotReading(
                self._q_all[part], self._dq_all[part], self._tau_all[part], self._ee_all[i]
            )

    # --- the Backend protocol ---------------------------------------------------------------

    def reset(self) -> None:
        """Everything at its initial state (robots at home, object on its support, unpushed)."""
        mj, m, d = self._mj, self.model, self.data
        for live, built in self._initial:
            live[:] = built
        mj.mj_resetData(m, d)
        for r in self.robots:
            d.qpos[r.home_adr] = r.home_q
            for follower, master, mult, offset in r.mimics:  # where the equality holds them
                d.qpos[follower] = mult * d.qpos[master] + offset
        self._torque_all[:] = 0.0
        self.external = np.zeros(3)
        self._ticks = 0
        d.xfrc_applied[:] = 0.0
        mj.mj_forward(m, d)
        self._refresh()

    def _refresh(self) -> None:
        """Readings from the state after the last step (kinematics current: see `step`)."""
        self._contacts = None
        np.copyto(self._obj_pos, self._xpos[self.object_body])
        np.take(self._xquat[self.object_body], _XYZW, out=self._obj_quat)  # MuJoCo's is w first
        np.take(self._qpos, self._qadr_all, out=self._q_all)
        np.take(self._qvel, self._dadr_all, out=self._dq_all)
        np.copyto(self._tau_all, self._torque_all)
        np.take(self._xpos, self._ee_bodies, axis=0, out=self._ee_tmp)
        np.add(self._ee_tmp, self._tip_offsets, out=self._ee_all)
        # each sensor's net force is the fingertip's (body1) on the object, world frame:
        # compression pushes the object along the approach, so it is f . a
        np.take(self._sensordata, self._force_idx, out=self._f_tmp)
        forces = (self._f_tmp.reshape(-1, 3) * self._approaches).sum(axis=1).tolist()
        for r, f in zip(self.robots, forces, strict=True):
            r.reading.force_true_n = f if f > 0.0 else 0.0  # an FSR reads compression only

    def read(self, index: int) -> RobotReading:
        """The reading of robot `index`."""
        return self.robots[index].reading

    def command(self, index: int, cmd: np.ndarray) -> None:
        """Actuated joint torques (N*m), clipped to the URDF effort limits."""
        r = self.robots[index]
        np.minimum(np.maximum(cmd, -r.effort, out=r.torque), r.effort, out=r.torque)

    def step(self) -> None:
        """Apply torques and external forces, advance one control period, refresh readings.

        Each physics step is mj_step2 (forces from the current torques, integration) then
        mj_step1 (kinematics, contacts and velocities of the new state), which together are
        one mj_step; the readings are then all of the state after the step, and the contact
        forces those that acted during it."""
        mj, m, d = self._mj, self.model, self.data
        np.copyto(self._ctrl, self._torque_all)  # held for the whole control period
        mj.mj_step2(m, d)
        if self.steps_per_tick > 1:  # step2 + (step1 + step2) x (n - 1) + step1, in one call
            mj.mj_step(m, d, self.steps_per_tick - 1)
        mj.mj_step1(m, d)
        self._ticks += 1
        if self._bad_qacc.number:  # MuJoCo reset the state after a divergence: stop, say so
            raise RuntimeError(
                f"MuJoCo diverged: accelerations blew up at {_dof_name(m, self._bad_qacc.lastinfo)}"
                "; lower backend.time_step_s"
            )
        self._refresh()

    def object_position(self) -> np.ndarray:
        """The object's true centre (world, m)."""
        return self._obj_pos

    # --- capabilities ---------------------------------------------------------------------

    def simulated_time_s(self) -> float:
        """Simulated time since reset (s)."""
        return self._ticks * self.setup.dt_s

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The block's centre (world, m) and orientation (quaternion x, y, z, w): the backend's
        own arrays, current until the next step (the loop copies them into its History)."""
        return self._obj_pos, self._obj_quat

    def true_contact(self, index: int) -> ContactForces:
        """Robot `index`'s fingertip contact with the block: normal and friction force (N),
        summed over its contact points with the block's pads (the contact sensor's slots:
        the largest TIP_CONTACT_SLOTS; a sphere on a pad makes one)."""
        if self._contacts is None:  # every robot's at once, from one gather of sensordata
            np.take(self._sensordata, self._contacts_idx, out=self._contacts_buf)
            self._contacts = tip_contacts(self._contacts_buf.tolist(), len(self.robots))
        return self._contacts[index]

    def add_object_force(self, force_n: np.ndarray) -> None:
        """Add a force on the object's centre (world, N) until removed."""
        self.external = self.external + np.asarray(force_n, float)
        self.data.xfrc_applied[self.object_body, :3] = self.external

    def withdraw_support(self) -> None:
        """Remove the support under the object (it stops colliding and disappears)."""
        if self._support >= 0:
            self.model.geom_contype[self._support] = 0
            self.model.geom_conaffinity[self._support] = 0
            self.model.geom_rgba[self._support, 3] = 0.0

    def set_object_stiffness(self, stiffness_n_per_m: float) -> None:
        """Change the block's contact stiffness (N/m): the pads' springs."""
        self.model.jnt_stiffness[self._pad_joints] = stiffness_n_per_m

    def set_object_friction(self, friction: float) -> None:
        """Change the block's friction coefficient (its pads and its core)."""
        self.model.geom_friction[self._pad_geoms, 0] = friction
        self.model.geom_friction[self._core_geom, 0] = friction

    def displace_object(self, offset_m: np.ndarray) -> None:
        """Teleport the block by offset_m (world, m), at rest: the grasp loses it."""
        d = self.data
        if self._obj_qadr >= 0:
            d.qpos[self._obj_qadr : self._obj_qadr + 3] += np.asarray(offset_m, float)
            d.qvel[self._obj_dadr : self._obj_dadr + 6] = 0.0
        d.qpos[self._pad_qadr] = 0.0
        d.qvel[self._pad_dadr] = 0.0
        self._mj.mj_forward(self.model, d)
        self._refresh()

    def close(self) -> None:
        """Nothing to release but memory; safe to call twice."""
        self._closed = True


def tip_contacts(values: list[float], n_robots: int) -> list[ContactForces]:
    """Each robot's contact with the object from its contact sensor's slots (`values`: robot
    by robot, TIP_CONTACT_SLOTS slots of force in the contact frame (normal, tangent 1, tangent
    2; N), normal and tangent 1 (world)): the normal forces summed, the friction forces summed
    as world vectors. An empty slot is all zeros. Plain floats: the loop asks every tick."""
    out = []
    width = 9 * TIP_CONTACT_SLOTS
    for i in range(n_robots):
        normal, slots = 0.0, []
        for base in range(i * width, (i + 1) * width, 9):
            fn = values[base]
            if fn != 0.0:
                normal += abs(fn)
                slots.append(base)
        if len(slots) <= 1:  # one contact: its friction's size in its own frame
            tangential = math.hypot(values[slots[0] + 1], values[slots[0] + 2]) if slots else 0.0
        else:
            sx = sy = sz = 0.0
            for b in slots:
                f1, f2 = values[b + 1], values[b + 2]
                nx, ny, nz, ax, ay, az = values[b + 3 : b + 9]
                bx, by, bz = ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax  # n x t1
                sx += f1 * ax + f2 * bx
                sy += f1 * ay + f2 * by
                sz += f1 * az + f2 * bz
            tangential = math.sqrt(sx * sx + sy * sy + sz * sz)
        out.append(ContactForces(normal, tangential))
    return out


def _dof_name(model, dof: int) -> str:
    """The joint that owns a degree of freedom, by name (for error messages)."""
    import mujoco

    if not 0 <= dof < model.nv:
        return f"DOF {dof}"
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(model.dof_jntid[dof]))
    return f"joint '{name}'"
