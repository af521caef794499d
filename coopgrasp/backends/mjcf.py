"""MJCF for the MuJoCo backend, generated from the same inputs as every other backend.

The robots come from their URDF (links, inertias, joints, limits, collision and visual geometry)
and robot.yaml (end-effector frame, actuated joints, loop closures, home pose) rather than from
MuJoCo's own URDF import, which knows nothing of robot.yaml:

- each URDF link is a body, each revolute / prismatic joint a hinge / slide with the URDF's
  limits, damping and friction (a continuous one an unbounded hinge); fixed joints weld a
  child body to its parent, and so do robot.yaml's locked joints, at their value (as
  Pinocchio's reduced model has them);
- robot.yaml's tool is in the URDF text already (coopgrasp/robots/model.py adds its link and
  collision sphere, fixed to its parent): a welded body with a sphere, the fingertip;
- a URDF <mimic> joint is a hinge / slide held to multiplier x master + offset by a `joint`
  equality (pybullet, which ignores <mimic>, drives it by a position motor instead);
- every actuated joint gets a torque motor whose control range is the URDF effort limit; the
  passive joints of a closed chain stay free;
- each loop closure is a `connect` equality between two sites: one at frame_a, one on frame_b's
  body where frame_a sits at home (the closure solved by Pinocchio), the pivot pybullet uses;
- collision classes keep the contact picture of the pybullet scene: only the fingertips touch
  the object (each its own compliant pad); fingertips and bars touch the floor and the support.

The object is a free box or upright cylinder whose compliance is explicit (see `_pad`): where
each robot presses it, a pad on a slide joint along the approach, with a joint spring of the
experiment's stiffness K_o (N/m) and damping (N*s/m), and a near-rigid contact against the
fingertip. Force over the pad's travel is then K_o by construction, whatever the effective
masses of the bodies around the contact, which a MuJoCo contact's own `solref` is not.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp.core.errors import BuildError

# Collision classes: a pair collides iff (type_a & affinity_b) or (type_b & affinity_a).
WORLD, CORE, PAD, LINK = 1, 2, 4, 16
CLASSES = {  # name -> (contype, conaffinity)
    "world": (WORLD, CORE),  # floor and support: the object's core rests on them
    "core": (CORE, WORLD),  # the object's rigid core: floor and support
    "link": (LINK, WORLD),  # robot bars: floor and support; never the object, which only
    # fingertips touch (as in the pybullet scene, whose bars stop short of their tips)
}
#: robot i's fingertip has collision bit 1 << (FIRST_TIP_BIT + i): it touches its own pad of the
#: object (a pad collides with that bit only), the floor and the support, never the core
FIRST_TIP_BIT = 5
MAX_ROBOTS = 31 - FIRST_TIP_BIT  # contype is a signed 32-bit int
#: contacts of one fingertip with the object that are reported one by one (the largest first);
#: a sphere on a pad makes one
TIP_CONTACT_SLOTS = 4


def tip_classes(index: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """(contype, conaffinity) of robot `index`'s fingertip and of its pad on the object."""
    bit = 1 << (FIRST_TIP_BIT + index)
    return (bit, WORLD), (PAD, bit)


MeshResolver = Callable[[Path, tuple[str | int, ...]], Path]


def _f(values: Any) -> str:
    """Space-separated floats for an MJCF attribute (repr precision: bit-exact round trip)."""
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def rpy_to_quat(rpy: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) -> unit quaternion (w, x, y, z)."""
    r, p, y = (0.5 * float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def rpy_to_matrix(rpy: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw -> rotation matrix (R = Rz(y) Ry(p) Rx(r))."""
    r, p, y = (float(a) for a in rpy)
    cx, sx, cy, sy, cz, sz = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _origin(el: ET.Element | None) -> tuple[np.ndarray, np.ndarray]:
    """xyz and rpy of a URDF <origin> (zeros if absent)."""
    if el is None:
        return np.zeros(3), np.zeros(3)
    xyz = np.array([float(v) for v in el.get("xyz", "0 0 0").split()])
    rpy = np.array([float(v) for v in el.get("rpy", "0 0 0").split()])
    return xyz, rpy


def _placed(el: ET.Element, xyz: np.ndarray, rpy: np.ndarray) -> None:
    if np.any(xyz):
        el.set("pos", _f(xyz))
    if np.any(rpy):
        el.set("quat", _f(rpy_to_quat(rpy)))


_MOVING = ("revolute", "continuous", "prismatic")


def _positive_definite(full: list[float]) -> bool:
    """Whether URDF inertia (ixx, iyy, izz, ixy, ixz, iyz) has positive eigenvalues."""
    xx, yy, zz, xy, xz, yz = full
    return bool(np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])).min() > 0)


def _axis_quat(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by `angle` (rad) about `axis` as a unit quaternion (w, x, y, z)."""
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.array([math.cos(angle / 2), *(math.sin(angle / 2) * u)])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of quaternions (w, x, y, z): rotation b, then a."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _moved(
    xyz: np.ndarray, rpy: np.ndarray, kind: str, axis: np.ndarray, value: float
) -> tuple[np.ndarray, np.ndarray]:
    """The child frame of a URDF joint at `value` (rad or m), in its parent's frame: position
    and quaternion (w, x, y, z) of origin * motion(axis, value)."""
    if kind == "prismatic":
        u = np.asarray(axis, float) / np.linalg.norm(axis)
        return np.asarray(xyz) + rpy_to_matrix(rpy) @ (value * u), rpy_to_quat(rpy)
    return np.asarray(xyz, float), _quat_mul(rpy_to_quat(rpy), _axis_quat(axis, value))


@dataclass
class RobotNames:
    """Where one robot lives in the generated model (MJCF names, all prefixed `<robot>/`)."""

    prefix: str
    joints: list[str]  # every URDF joint that moves, in Pinocchio q order
    actuated: list[str]  # the actuated joints, in spec order
    motors: list[str]  # one torque actuator per actuated joint, in spec order
    ee_body: str  # the body whose origin is the end-effector frame
    tip_geoms: list[str]  # the fingertip's collision geoms (they touch the object's pads)
    tip_mass_kg: float  # mass of the fingertip's link (URDF)
    effort: np.ndarray  # torque limits of the actuated joints (N*m or N)
    force_sensor: str = ""  # contact sensor: net force of the object on the fingertip (world)
    contact_sensor: str = ""  # contact sensor: the fingertip's contacts with the object, each
    # as force (normal, tangent 1, tangent 2), normal and tangent 1 (world): TIP_CONTACT_SLOTS x 9
    # mimic followers: (follower joint, master joint, multiplier, offset), q_f = m q_m + offset
    mimics: list[tuple[str, str, float, float]] = field(default_factory=list)


@dataclass
class Scene:
    """The generated MJCF and the names the backend looks up in the compiled model."""

    xml: str
    robots: list[RobotNames]
    object_body: str = "object"
    object_joint: str = "object/free"
    pads: list[tuple[str, str]] = field(default_factory=list)  # (pad joint, pad geom) per robot
    support_geom: str | None = None


def _frame_body(urdf: ET.Element, frame: str) -> str | None:
    """The URDF link whose origin is `frame`: the link itself, or a joint's child link."""
    for link in urdf.findall("link"):
        if link.get("name") == frame:
            return frame
    for joint in urdf.findall("joint"):
        if joint.get("name") == frame:
            child = joint.find("child")
            return None if child is None else child.get("link")
    return None


class _RobotBuilder:
    """One robot's bodies, actuators and closures in MJCF."""

    def __init__(
        self,
        setup: Any,
        assets: ET.Element,
        resolve_mesh: MeshResolver,
        index: int = 0,
    ) -> None:
        self.setup = setup
        self.tip_class = tip_classes(index)[0]
        self.kin = setup.kinematics
        self.model = self.kin.robot
        self.spec = self.model.spec
        self.prefix = f"{setup.name}/"
        self.assets = assets
        self.resolve_mesh = resolve_mesh
        self.urdf = ET.fromstring(self.model.urdf_text)
        self.materials = {
            m.get("name"): m.find("color").get("rgba")
            for m in self.urdf.iter("material")
            if m.find("color") is not None and m.get("name")
        }
        self.meshes: dict[str, str] = {}
        self.tip_link = _frame_body(self.urdf, self.spec.ee_frame)
        self.collision_geoms: list[tuple[str, str]] = []  # (MJCF geom, URDF link)
        self.bodies: dict[str, ET.Element] = {}  # URDF link -> its MJCF body
        self.tip_mass_kg = 0.0

    def n(self, name: str) -> str:
        return self.prefix + name

    def build(self, world: ET.Element, actuators: ET.Element, equality: ET.Element) -> RobotNames:
        links = {link.get("name"): link for link in self.urdf.findall("link")}
        children: dict[str, list[ET.Element]] = {}
        parent_of: dict[str, str] = {}
        for j in self.urdf.findall("joint"):
            parent = j.find("parent").get("link")
            child = j.find("child").get("link")
            children.setdefault(parent, []).append(j)
            parent_of[child] = parent
        roots = [name for name in links if name not in parent_of]
        if len(roots) != 1:
            raise BuildError(
                (*self.setup.path, "spec", "urdf"),
                f"the URDF must be one tree with one root link; roots: {', '.join(roots)}",
            )
        base = ET.SubElement(world, "body", name=self.n(roots[0]))
        self.bodies[roots[0]] = base
        entry = self.setup.entry
        _placed(base, np.asarray(entry.base.position_m), np.asarray(entry.base.rpy_rad))
        self._link(base, links[roots[0]])
        self._tree(base, roots[0], links, children)
        for name in self.model.actuated_names:
            jid = self.model.model.getJointId(name)
            effort = float(self.model.effort[self.model.model.joints[jid].idx_q])
            ET.SubElement(
                actuators,
                "motor",
                name=self.n(name + "/motor"),
                joint=self.n(name),
                ctrlrange=_f([-effort, effort]),
                ctrllimited="true",
            )
        self._closures(equality)
        mimics = []
        for m in self.model.mimics:  # URDF <mimic>: MuJoCo's joint equality, q_f = a0 + a1 q_m
            follower, master = self.n(m.follower), self.n(m.master)
            ET.SubElement(
                equality, "joint", name=self.n(f"mimic/{m.follower}"), joint1=follower,
                joint2=master, polycoef=_f([m.offset, m.multiplier, 0.0, 0.0, 0.0]),
            )  # fmt: skip
            mimics.append((follower, master, m.multiplier, m.offset))
        ee_body = self.tip_link
        tip_geoms = [g for g, link in self.collision_geoms if link == ee_body]
        if not tip_geoms:
            raise BuildError(
                (*self.setup.path, "spec", "ee_frame"),
                f"link '{ee_body}' (of ee_frame '{self.spec.ee_frame}') has no collision "
                "geometry: the fingertip needs one to touch the object",
            )
        q_idx = self.model.actuated
        return RobotNames(
            prefix=self.prefix,
            joints=[self.n(j) for j in self.model.joint_names],
            actuated=[self.n(j) for j in self.model.actuated_names],
            motors=[self.n(j + "/motor") for j in self.model.actuated_names],
            ee_body=self.n(ee_body),
            tip_geoms=tip_geoms,
            tip_mass_kg=self.tip_mass_kg,
            effort=self.model.effort[q_idx].copy(),
            mimics=mimics,
        )

    def _tree(self, body: ET.Element, link_name: str, links: dict, children: dict) -> None:
        for j in children.get(link_name, []):
            child_name = j.find("child").get("link")
            xyz, rpy = _origin(j.find("origin"))
            child = ET.SubElement(body, "body", name=self.n(child_name))
            self.bodies[child_name] = child
            kind, name = j.get("type"), j.get("name")
            axis_el = j.find("axis")
            xyz_axis = axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0"
            axis = np.array([float(v) for v in xyz_axis.split()])
            if kind in _MOVING and name in self.model.locked:
                # a locked joint is gone (as in Pinocchio's reduced model): its child is welded
                # to the parent where the joint's value puts it
                pos, quat = _moved(xyz, rpy, kind, axis, self.model.locked[name])
                child.set("pos", _f(pos))
                child.set("quat", _f(quat))
            elif kind in _MOVING:
                _placed(child, xyz, rpy)
                self._joint(child, j, kind, axis)
            elif kind == "fixed":
                _placed(child, xyz, rpy)
            else:
                raise BuildError(
                    (*self.setup.path, "spec", "urdf"),
                    f"joint '{name}' is {kind}; the MuJoCo backend takes revolute, continuous, "
                    "prismatic and fixed joints",
                )
            self._link(child, links[child_name])
            self._tree(child, child_name, links, children)

    def _joint(self, child: ET.Element, j: ET.Element, kind: str, axis: np.ndarray) -> None:
        """A URDF joint that moves as a hinge or slide with its limits, damping and friction
        (a continuous joint unbounded, as Pinocchio reads it: coopgrasp/robots/model.py)."""
        joint = ET.SubElement(
            child,
            "joint",
            name=self.n(j.get("name")),
            type="slide" if kind == "prismatic" else "hinge",
            axis=_f(axis),
        )
        limit = j.find("limit")
        bounded = kind != "continuous" and limit is not None
        if bounded and (limit.get("lower") or limit.get("upper")):
            lo, hi = float(limit.get("lower", 0)), float(limit.get("upper", 0))
            joint.set("range", _f([lo, hi]))
            joint.set("limited", "true")
        dyn = j.find("dynamics")
        if dyn is not None:
            if float(dyn.get("damping", 0)):
                joint.set("damping", _f(float(dyn.get("damping"))))
            if float(dyn.get("friction", 0)):
                joint.set("frictionloss", _f(float(dyn.get("friction"))))

    def _link(self, body: ET.Element, link: ET.Element) -> None:
        name = link.get("name")
        inertial = link.find("inertial")
        mass = 0.0
        if inertial is not None and inertial.find("mass") is not None:
            mass = float(inertial.find("mass").get("value"))
        if mass > 0.0:
            xyz, rpy = _origin(inertial.find("origin"))
            if name == self.tip_link:
                self.tip_mass_kg = mass
            i = inertial.find("inertia")
            keys = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
            full = [float(i.get(k, 0)) if i is not None else 0.0 for k in keys]
            el = ET.SubElement(body, "inertial", pos=_f(xyz), mass=_f(mass))
            if _positive_definite(full):
                el.set("fullinertia", _f(full))
            else:  # a point mass (Pinocchio takes it; MuJoCo needs an inertia > 0)
                el.set("diaginertia", "1e-12 1e-12 1e-12")
            if np.any(rpy):
                el.set("quat", _f(rpy_to_quat(rpy)))
        else:  # MuJoCo needs mass on moving bodies; a massless URDF link is a frame
            ET.SubElement(
                body, "inertial", pos="0 0 0", mass="1e-6", diaginertia="1e-12 1e-12 1e-12"
            )
        is_tip = name == self.tip_link
        for k, col in enumerate(link.findall("collision")):
            geom = self._geom(body, col, f"{name}/collision{k}")
            if geom is None:
                continue
            contype, affinity = self.tip_class if is_tip else CLASSES["link"]
            geom.set("contype", str(contype))
            geom.set("conaffinity", str(affinity))
            geom.set("group", "3")
            geom.set("rgba", "0.5 0.5 0.5 0")  # invisible: the visual geoms show the robot
            self.collision_geoms.append((geom.get("name"), name))
        for k, vis in enumerate(link.findall("visual")):
            geom = self._geom(body, vis, f"{name}/visual{k}")
            if geom is None:
                continue
            geom.set("contype", "0")
            geom.set("conaffinity", "0")
            geom.set("group", "1")
            geom.set("mass", "0")  # the URDF's inertial block is the mass
            mat = vis.find("material")
            rgba = None
            if mat is not None:
                color = mat.find("color")
                rgba = (
                    color.get("rgba") if color is not None else self.materials.get(mat.get("name"))
                )
            if rgba:
                geom.set("rgba", rgba)

    def _geom(self, body: ET.Element, el: ET.Element, name: str) -> ET.Element | None:
        geometry = el.find("geometry")
        if geometry is None or len(geometry) == 0:
            return None
        shape = geometry[0]
        xyz, rpy = _origin(el.find("origin"))
        geom = ET.Element("geom", name=self.n(name))
        if shape.tag == "box":
            size = np.array([float(v) for v in shape.get("size").split()])
            geom.set("type", "box")
            geom.set("size", _f(size / 2))
        elif shape.tag == "sphere":
            geom.set("type", "sphere")
            geom.set("size", _f(float(shape.get("radius"))))
        elif shape.tag == "cylinder":
            geom.set("type", "cylinder")
            geom.set("size", _f([float(shape.get("radius")), float(shape.get("length")) / 2]))
        elif shape.tag == "mesh":
            geom.set("type", "mesh")
            geom.set("mesh", self._mesh(shape, name))
        else:
            return None
        _placed(geom, xyz, rpy)
        geom.set("mass", "0")  # inertia comes from the URDF's <inertial>, not from geometry
        body.append(geom)
        return geom

    def _mesh(self, shape: ET.Element, name: str) -> str:
        filename = shape.get("filename", "")
        if filename.startswith("file://"):
            filename = filename[len("file://") :]
        path = self.resolve_mesh(Path(filename), (*self.setup.path, "spec", "urdf"))
        scale = shape.get("scale")
        key = f"{path}|{scale}"
        if key not in self.meshes:
            mesh_name = self.n(f"mesh{len(self.meshes)}")
            el = ET.SubElement(self.assets, "mesh", name=mesh_name, file=str(path))
            if scale:
                el.set("scale", scale)
            self.meshes[key] = mesh_name
        return self.meshes[key]

    def _closures(self, equality: ET.Element) -> None:
        import pinocchio as pin

        model = self.model.model
        data = model.createData()
        pin.forwardKinematics(model, data, self.kin.home_q)
        pin.updateFramePlacements(model, data)
        for i, lc in enumerate(self.spec.loop_closures):
            where = (*self.setup.path, "spec", "loop_closures", i)
            la = _frame_body(self.urdf, lc.frame_a)
            lb = _frame_body(self.urdf, lc.frame_b)
            for frame, link, key in ((lc.frame_a, la, "frame_a"), (lc.frame_b, lb, "frame_b")):
                if link is None:
                    raise BuildError((*where, key), f"frame '{frame}' is not a URDF link or joint")
            oa = data.oMf[model.getFrameId(lc.frame_a)]
            ob = data.oMf[model.getFrameId(lc.frame_b)]
            pivot = ob.rotation.T @ (oa.translation - ob.translation)  # frame_a seen from b
            body_a, body_b = self.bodies[la], self.bodies[lb]
            sa, sb = self.n(f"closure{i}/a"), self.n(f"closure{i}/b")
            ET.SubElement(body_a, "site", name=sa, pos="0 0 0", size="0.002")
            ET.SubElement(body_b, "site", name=sb, pos=_f(pivot), size="0.002")
            ET.SubElement(equality, "connect", name=self.n(f"closure{i}"), site1=sa, site2=sb)


def scene_xml(
    setup: Any,
    config: Any,
    resolve_mesh: MeshResolver,
) -> Scene:
    """The whole scene (robots, object with its pads, support, floor) as MJCF text.

    `setup` is the BackendSetup, `config` the MujocoBackendConfig; `resolve_mesh(path, where)`
    returns a mesh file MuJoCo can read (or raises a located BuildError)."""
    exp = setup.experiment
    obj = exp.object
    root = ET.Element("mujoco", model=exp.name)
    ET.SubElement(root, "compiler", angle="radian", autolimits="true", balanceinertia="false")
    ET.SubElement(
        root,
        "option",
        timestep=_f(config.time_step_s),
        gravity=_f(config.gravity_m_s2),
        integrator=config.integrator,
        cone=config.cone,
        impratio=_f(config.impratio),
        noslip_iterations=str(config.noslip_iterations),
        iterations=str(config.solver_iterations),
        tolerance="1e-10",  # Newton needs ~3 iterations in the grasp: converge, do not stop
        # early (the forces would depend on where the solver stopped)
    )
    stiff = f"{2 * config.time_step_s!r} 1"  # the fastest stable time constant: two steps
    rigid = "0.99 0.999 0.0001 0.5 2"  # impedance near 1: a near-rigid contact, a tiny width
    default = ET.SubElement(root, "default")
    # contacts overdamped (the stiffness goes as 1 / ratio^2; the heavier pad makes up for it)
    contact = f"{2 * config.time_step_s!r} {config.contact_damping_ratio!r}"
    ET.SubElement(default, "geom", solref=contact, solimp=rigid)
    ET.SubElement(default, "equality", solref=stiff, solimp=rigid)
    ET.SubElement(default, "joint", solreflimit=stiff, solimplimit=rigid)
    assets = ET.SubElement(root, "asset")
    world = ET.SubElement(root, "worldbody")
    actuators = ET.SubElement(root, "actuator")
    equality = ET.SubElement(root, "equality")
    sensors = ET.SubElement(root, "sensor")

    scene = Scene(xml="", robots=[])
    if config.floor:
        w = CLASSES["world"]
        ET.SubElement(
            world, "geom", name="floor", type="plane", size="2 2 0.01",
            contype=str(w[0]), conaffinity=str(w[1]), rgba="0.8 0.8 0.8 1",
        )  # fmt: skip
    half = np.asarray(obj.shape.half_extents_m(), float)
    start = np.asarray(obj.position_m, float)
    if config.support:
        top = start[2] - half[2]
        if top <= 0:
            raise BuildError(
                ("object", "position_m"), "the object must be above the floor (z > half its height)"
            )
        w = CLASSES["world"]
        ET.SubElement(
            world, "geom", name="support", type="box",
            pos=_f([start[0], start[1], top / 2]), size=_f([half[0] * 0.6, half[1] * 0.6, top / 2]),
            friction=_f([config.support_friction, 0.0, 0.0]), priority="2",
            contype=str(w[0]), conaffinity=str(w[1]), rgba="0.4 0.3 0.2 1",
        )  # fmt: skip
        scene.support_geom = "support"

    # the object: a rigid core and one compliant pad per approached face
    body = ET.SubElement(world, "body", name=scene.object_body, pos=_f(start))
    if not config.object_fixed:
        ET.SubElement(body, "freejoint", name=scene.object_joint)
    n_pads = len(setup.robots)
    stiffest = max_stiffness_n_per_m(exp)
    if len(setup.robots) > MAX_ROBOTS:
        raise BuildError(("robots",), f"the mujoco backend takes at most {MAX_ROBOTS} robots")
    for i, r in enumerate(setup.robots):
        if r.kinematics is None:
            raise BuildError(
                (*r.path, "spec"), "the mujoco backend needs a robot spec (spec: robot.yaml)"
            )
        builder = _RobotBuilder(r, assets, resolve_mesh, i)
        scene.robots.append(builder.build(world, actuators, equality))
    tip_mass = min(r.tip_mass_kg for r in scene.robots)
    pad_mass = pad_mass_kg(stiffest, tip_mass, config)
    core_mass = obj.mass_kg - n_pads * pad_mass
    if core_mass <= 0.5 * obj.mass_kg:
        raise BuildError(
            ("object", "mass_kg"),
            f"{obj.mass_kg:g} kg is too light for its compliant pads ({pad_mass:.3g} kg each at "
            f"{stiffest:g} N/m): lower backend.pad_fingertip_mass_ratio or time_step_s",
        )
    c = CLASSES["core"]
    ET.SubElement(
        body, "geom", name="object/core", **_shape(obj.shape), mass=_f(core_mass),
        friction=_f([obj.friction, 0.0, 0.0]), contype=str(c[0]), conaffinity=str(c[1]),
        rgba="0.9 0.9 0.85 1",
    )  # fmt: skip
    for i, r in enumerate(setup.robots):
        scene.pads.append(_pad(body, r, i, obj, half, pad_mass, config))

    for names in scene.robots:  # the net force of the object on each fingertip, world frame
        ET.SubElement(
            sensors, "contact", name=names.prefix + "tip_force", body1=names.ee_body,
            subtree2=scene.object_body, data="force", reduce="netforce",
        )  # fmt: skip
        names.force_sensor = names.prefix + "tip_force"
    for names in scene.robots:  # and its contacts one by one: force in the contact frame, frame
        ET.SubElement(
            sensors, "contact", name=names.prefix + "tip_contacts", body1=names.ee_body,
            subtree2=scene.object_body, data="force normal tangent", reduce="maxforce",
            num=str(TIP_CONTACT_SLOTS),
        )  # fmt: skip
        names.contact_sensor = names.prefix + "tip_contacts"
    for parent in (assets, actuators, equality, sensors):
        if len(parent) == 0:
            root.remove(parent)
    ET.indent(root)
    scene.xml = ET.tostring(root, encoding="unicode")
    return scene


def max_stiffness_n_per_m(experiment: Any) -> float:
    """The stiffest K_o of a run (N/m): the object's, or one a `set_object_stiffness` sets."""
    from coopgrasp.config.components import SetObjectStiffnessConfig

    changes = [
        e.stiffness_n_per_m for e in experiment.events if isinstance(e, SetObjectStiffnessConfig)
    ]
    return max([experiment.object.stiffness_n_per_m, *changes])


def pad_mass_kg(stiffness_n_per_m: float, fingertip_mass_kg: float, config: Any) -> float:
    """Mass of one compliant pad (kg): `pad_fingertip_mass_ratio` of the lightest fingertip
    (light against the finger pressing it, not so light that the contact solve is ill
    conditioned), and at least what keeps its spring's period at `stiffness_n_per_m` above
    `pad_min_period_steps` physics steps, m = K (T / 2 pi)^2 (the spring is explicit)."""
    period_s = config.pad_min_period_steps * config.time_step_s
    stable = stiffness_n_per_m * (period_s / (2 * math.pi)) ** 2
    return max(config.pad_fingertip_mass_ratio * fingertip_mass_kg, stable)


def _shape(shape: Any) -> dict[str, str]:
    """MJCF geom attributes of the object's shape: a box, or an upright cylinder (MuJoCo's
    cylinder axis is its z, as the experiment's)."""
    from coopgrasp.config.schema import CylinderShape

    if isinstance(shape, CylinderShape):
        return {"type": "cylinder", "size": _f([shape.radius_m, shape.height_m / 2])}
    return {"type": "box", "size": _f(np.asarray(shape.half_extents_m(), float))}


def _pad(
    body: ET.Element,
    robot: Any,
    index: int,
    obj: Any,
    half: np.ndarray,
    mass: float,
    config: Any,
) -> tuple[str, str]:
    """A compliant pad where robot `robot` (the `index`-th) presses the object, on a slide joint
    along the approach: its spring is K_o (N/m) with the object's damping, its travel limited
    at the object's surface. Only that robot's fingertip touches it (`tip_classes`).

    On a box the pad is a thin slab flush with the face the approach axis hits (an approach
    along a world axis); on a cylinder, whose surface a finger may press from any direction,
    it is the whole cylinder, sliding along the approach inside the rigid core, so the
    fingertip meets the true curved surface wherever it touches."""
    from coopgrasp.config.schema import CylinderShape

    a = np.asarray(robot.entry.approach_axis, float)
    a = a / np.linalg.norm(a)
    name = f"object/pad_{robot.name}"
    own = tip_classes(index)[1]
    if isinstance(obj.shape, CylinderShape):
        normal = -a  # the pad moves along -normal: with the finger
        pad = ET.SubElement(body, "body", name=name)
        travel = obj.shape.half_extent_along(tuple(a))
        geom = {**_shape(obj.shape), "rgba": "0.95 0.95 0.9 0"}  # drawn by the core
    else:
        k = int(np.argmax(np.abs(a)))
        if abs(a[k]) < 0.999:  # the pads sit on the faces of an axis-aligned box
            raise BuildError(
                (*robot.path, "approach_axis"),
                "the mujoco backend's box pads need an approach along a world axis "
                f"(x, y or z), got {list(a)} (a cylinder takes any)",
            )
        normal = np.zeros(3)
        normal[k] = -np.sign(a[k])  # outward normal of the face the finger pushes
        thick = min(config.pad_thickness_m, half[k])
        size = half.copy()
        size[k] = thick / 2
        pad = ET.SubElement(body, "body", name=name, pos=_f(normal * (half[k] - thick / 2)))
        travel = half[k] * 2 - thick  # the pad may sink through the block, no further
        geom = {"type": "box", "size": _f(size), "rgba": "0.95 0.95 0.9 1"}
    ET.SubElement(
        pad, "joint", name=name + "/slide", type="slide", axis=_f(normal),
        range=_f([-travel, 0.0]), limited="true", stiffness=_f(obj.stiffness_n_per_m),
        damping=_f(obj.damping_n_s_per_m), springref="0",
    )  # fmt: skip
    ET.SubElement(
        pad, "geom", name=name + "/geom", **geom, mass=_f(mass),
        friction=_f([obj.friction, config.torsional_friction_m, config.rolling_friction_m]),
        condim=str(config.condim), priority="1", contype=str(own[0]), conaffinity=str(own[1]),
    )  # fmt: skip
    return name + "/slide", name + "/geom"
