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
from coopgrasp.native.span import MujocoStepper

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
        self.neg_effort = -self.effort  # the clip's lower bound, made once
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
        d = self.data
        self._shared_readings()
        if not np.array_equal(self._motors_all, np.arange(m.nu)):  # built robot by robot
            raise RuntimeError("the scene's motors are not in the robots' command order")
        self._ctrl = d.ctrl  # so the torques are copied in, not scattered
        self._sensordata = d.sensordata
        self.external = np.zeros(3)
        self._ticks = 0
        self._closed = False

    def _shared_readings(self) -> None:
        """Every reading as a view into one buffer that a single gather from MjData refills:
        joint positions and velocities, fingertip bodies, the object's pose, the force sensors
        and the fingertips' contact forces, of all robots. A numpy call costs about 1 us
        whatever its size, so the refresh is a few calls however many robots there are."""
        d, robots = self.data, self.robots
        nr = len(robots)
        sizes = [len(r.qadr) for r in robots]
        cuts = np.cumsum([0, *sizes])
        n = int(cuts[-1])
        arena, where = _arena(
            {"qpos": d.qpos, "qvel": d.qvel, "xpos": d.xpos, "xquat": d.xquat, "sd": d.sensordata}
        )
        xyz = np.arange(3)
        ee = [3 * r.ee_body + c for r in robots for c in xyz]
        force = [r.force_adr + c for r in robots for c in xyz]
        slots = [
            r.contacts_adr + 9 * k + c
            for r in robots
            for k in range(TIP_CONTACT_SLOTS)
            for c in xyz
        ]  # the force (normal, tangent 1, tangent 2) of each slot
        parts = [  # (name, indices into arena): the gather's layout, in order
            ("q", where["qpos"] + np.concatenate([r.qadr for r in robots])),
            ("dq", where["qvel"] + np.concatenate([r.dadr for r in robots])),
            ("ee", where["xpos"] + np.array(ee, dtype=int)),
            ("pos", where["xpos"] + 3 * self.object_body + xyz),
            ("quat", where["xquat"] + 4 * self.object_body + _XYZW),  # MuJoCo's is w first
            ("force", where["sd"] + np.array(force, dtype=int)),
            ("slots", where["sd"] + np.array(slots, dtype=int)),
        ]
        self._arena = arena
        self._gather_idx = np.concatenate([idx for _, idx in parts]).astype(np.intp)
        self._gathered = np.zeros(self._gather_idx.size)
        view, at = {}, 0
        self._layout: dict[str, int] = {}  # where each part starts in the gathered buffer
        for name, idx in parts:
            view[name] = self._gathered[at : at + idx.size]
            self._layout[name] = at
            at += idx.size
        self._q_all, self._dq_all = view["q"], view["dq"]
        self._ee_raw = view["ee"].reshape(nr, 3)
        self._obj_pos, self._obj_quat = view["pos"], view["quat"]
        self._slots = view["slots"]
        self._f_all = view["force"]
        self._approaches = [tuple(r.approach.tolist()) for r in robots]  # each sensor axis
        self._tip_offsets = np.array([r.tip_offset for r in robots])
        self._contacts: list[ContactForces] | None = None  # this tick's, once asked
        self._motors_all = np.concatenate([r.motors for r in robots])
        self._tau_all, self._torque_all = np.zeros(n), np.zeros(n)
        self._ee_all = np.zeros((nr, 3))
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
        self._arena.take(self._gather_idx, out=self._gathered)  # the method: no numpy wrapper
        np.copyto(self._tau_all, self._torque_all)
        np.add(self._ee_raw, self._tip_offsets, out=self._ee_all)
        # each sensor's net force is the fingertip's (body1) on the object, world frame:
        # compression pushes the object along the approach, so it is f . a (in plain floats,
        # as the native span computes it: the same bits either way)
        f = self._f_all.tolist()
        for i, (r, (ax, ay, az)) in enumerate(zip(self.robots, self._approaches, strict=True)):
            v = f[3 * i] * ax + f[3 * i + 1] * ay + f[3 * i + 2] * az
            r.reading.force_true_n = v if v > 0.0 else 0.0  # an FSR reads compression only

    def read(self, index: int) -> RobotReading:
        """The reading of robot `index`."""
        return self.robots[index].reading

    def command(self, index: int, cmd: np.ndarray) -> None:
        """Actuated joint torques (N*m), clipped to the URDF effort limits."""
        r = self.robots[index]
        np.minimum(np.maximum(cmd, r.neg_effort, out=r.torque), r.effort, out=r.torque)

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
        self._diverged()
        self._refresh()

    def _diverged(self) -> None:
        """Raise if MuJoCo reset the state after a divergence: stop, say where."""
        if self._bad_qacc.number:
            raise RuntimeError(
                "MuJoCo diverged: accelerations blew up at "
                f"{_dof_name(self.model, self._bad_qacc.lastinfo)}; lower backend.time_step_s"
            )

    def object_position(self) -> np.ndarray:
        """The object's true centre (world, m)."""
        return self._obj_pos

    # --- capabilities ---------------------------------------------------------------------

    def native_stepper(self) -> MujocoStepper:
        """The arrays and addresses a compiled span steps this backend with (StepsNatively)."""
        import mujoco

        d = self.data
        warn = d.warning.number  # int32 counters, one per warning, in MjData itself
        bad = warn.__array_interface__["data"][0]
        bad += int(mujoco.mjtWarning.mjWARN_BADQACC) * warn.strides[0]
        cuts = np.cumsum([0] + [len(r.qadr) for r in self.robots]).tolist()
        return MujocoStepper(
            arena=self._arena,
            gather_idx=self._gather_idx,
            gathered=self._gathered,
            layout=self._layout,
            tau=self._tau_all,
            torque=self._torque_all,
            effort=np.concatenate([r.effort for r in self.robots]),
            ee=self._ee_all,
            ctrl=self._ctrl,
            sensordata=self._sensordata,
            motor_at=cuts,
            approach=np.array([r.approach for r in self.robots], float),
            tip_offset=self._tip_offsets,
            contacts_adr=[r.contacts_adr for r in self.robots],
            n_slots=TIP_CONTACT_SLOTS,
            steps_per_tick=self.steps_per_tick,
            bad_qacc=bad,
            model=self.model._address,
            data=d._address,
        )

    def stepped_natively(self, ticks: int, force_true_n: list[float], failure: str) -> None:
        """A compiled span stepped `ticks` ticks: the tick count and the readings' forces;
        MuJoCo's error, or a divergence, raised as `step` raises them."""
        self._ticks += ticks
        self._contacts = None
        for r, f in zip(self.robots, force_true_n, strict=True):
            r.reading.force_true_n = f
        if failure:
            raise self._mj.FatalError(failure)
        self._diverged()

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
        if self._contacts is None:  # every robot's at once, from the refresh's gather
            self._contacts = tip_contacts(
                self._slots.tolist(), self._sensordata, [r.contacts_adr for r in self.robots]
            )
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


def tip_contacts(
    forces: list[float], sensordata: np.ndarray, addresses: list[int]
) -> list[ContactForces]:
    """Each robot's contact with the object from its contact sensor's slots: `forces` holds,
    robot by robot, TIP_CONTACT_SLOTS slots of force in the contact frame (normal, tangent 1,
    tangent 2; N), an empty slot all zeros; `sensordata` at `addresses` the whole slots (force,
    normal, tangent 1: world), read only when a fingertip has several contacts. The normal
    forces are summed, the friction forces summed as world vectors. Plain floats: the loop
    asks every tick, and a sphere on a pad makes one contact."""
    out = []
    width = 3 * TIP_CONTACT_SLOTS
    for i, adr in enumerate(addresses):
        base = i * width
        if not any(forces[base + 3 : base + width : 3]):  # at most one contact (the largest
            # comes first): its friction's size in its own frame
            fn, f1, f2 = forces[base : base + 3]
            out.append(ContactForces(abs(fn), math.sqrt(f1 * f1 + f2 * f2)))  # as span.c
            continue
        found = [k for k in range(TIP_CONTACT_SLOTS) if forces[base + 3 * k] != 0.0]
        normal = sx = sy = sz = 0.0
        for k in found:
            fn, f1, f2, nx, ny, nz, ax, ay, az = sensordata[adr + 9 * k : adr + 9 * k + 9].tolist()
            bx, by, bz = ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax  # n x t1
            normal += abs(fn)
            sx += f1 * ax + f2 * bx
            sy += f1 * ay + f2 * by
            sz += f1 * az + f2 * bz
        out.append(ContactForces(normal, math.sqrt(sx * sx + sy * sy + sz * sz)))
    return out


def _arena(arrays: dict[str, np.ndarray]) -> tuple[np.ndarray, dict[str, int]]:
    """One float64 view over the span of memory from the first to the end of the last of
    `arrays` (MjData's own), and where each starts in it (elements). MjData allocates its
    arrays once, in one buffer, each 8-byte aligned (checked), so a single np.take over this
    view gathers from all of them; the gather's indices only ever address the arrays' own
    elements. The view lives as long as the MjData, which the backend keeps."""
    import ctypes

    start = {name: a.__array_interface__["data"][0] for name, a in arrays.items()}
    base = min(start.values())
    end = max(start[name] + a.nbytes for name, a in arrays.items())
    arena = np.ctypeslib.as_array((ctypes.c_double * ((end - base) // 8)).from_address(base))
    where = {}
    for name, a in arrays.items():
        offset, rest = divmod(start[name] - base, 8)
        if rest or a.dtype != np.float64 or not a.flags["C_CONTIGUOUS"]:
            raise RuntimeError(f"MjData.{name} is not where the gather expects it")
        if a.size and not np.shares_memory(arena[offset : offset + a.size], a):
            raise RuntimeError(f"MjData.{name} is outside the gathered buffer")
        where[name] = offset
    return arena, where


def _dof_name(model, dof: int) -> str:
    """The joint that owns a degree of freedom, by name (for error messages)."""
    import mujoco

    if not 0 <= dof < model.nv:
        return f"DOF {dof}"
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(model.dof_jntid[dof]))
    return f"joint '{name}'"
