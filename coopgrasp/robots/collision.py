"""A robot's collision geometry against itself and the scene (floor, the object, its support,
the other robots): what a start pose must be clear of.

The shapes are the URDF's <collision> elements, read by Pinocchio, with every mesh replaced by
its convex hull (what pybullet collides for a moving link, and what gives a signed distance, so
a penetration has a depth). Distances come from coal (hpp-fcl), Pinocchio's collision library.
Frames: the robot's geometry lives in its base frame (Pinocchio's world is the base); scene
obstacles are given in the world and placed through the base pose. Units: m.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from coopgrasp.config.schema import CylinderShape

#: a penetration shallower than this is contact, not collision (m): URDF shapes resting on each
#: other, convex hulls a hair too big
PENETRATION_TOL_M = 1e-3


def _coal() -> Any:
    """coal (Pinocchio >= 3.4 wheels), or its former name hpp-fcl."""
    try:
        import coal

        return coal
    except ImportError:  # older pin wheels bring hppfcl
        import hppfcl

        return hppfcl


@dataclass(frozen=True)
class Obstacle:
    """A fixed shape of the scene, in the world frame."""

    name: str  # how a message names it: "the floor", "the object", "parallel's link 'x'"
    shape: Any  # a coal collision geometry (Box, Cylinder, Convex, Sphere, ...)
    rotation: np.ndarray  # world orientation of the shape (3 x 3)
    position_m: np.ndarray  # world position of the shape's origin (m)
    tip_may_touch: bool = False  # the fingertip may touch it (the object: that is the point)


@dataclass(frozen=True)
class Penetration:
    """Two shapes overlapping at a configuration."""

    link: str  # the robot's link
    other: str  # what it is inside: "the floor", "the object", "link 'x'", "arm's link 'y'"
    depth_m: float  # how deep (m, > 0)

    def text(self) -> str:
        """'forearm_link is 250 mm inside the floor'."""
        return f"{self.link} is {self.depth_m * 1000:.0f} mm inside {self.other}"


def describe(found: Sequence[Penetration], most: int = 3) -> str:
    """The deepest few penetrations, as one clause."""
    text = "; ".join(p.text() for p in found[:most])
    more = len(found) - most
    return text + (f" (and {more} more)" if more > 0 else "")


def scene_obstacles(exp: Any) -> list[Obstacle]:
    """The fixed scene of an experiment, in the world: the floor (z = 0) and the object's
    support where the backend has them (its `floor` / `support` fields), and the object at its
    true start pose (the one fingertip may touch)."""
    coal = _coal()
    eye = np.eye(3)
    out: list[Obstacle] = []
    backend, obj = exp.backend, exp.object
    fields = type(backend).model_fields
    if "floor" in fields and backend.floor:
        # a slab 2 m deep under z = 0 (a box, not a half-space: GJK/EPA gives its depth)
        out.append(Obstacle("the floor", coal.Box(40.0, 40.0, 2.0), eye, np.array([0, 0, -1.0])))
    half = np.asarray(obj.shape.half_extents_m(), float)
    centre = np.asarray(obj.position_m, float)
    if "support" in fields and backend.support and centre[2] - half[2] > 0:
        top = centre[2] - half[2]  # the support's box of both simulators (pybullet, mjcf)
        box = coal.Box(2 * half[0] * 0.6, 2 * half[1] * 0.6, top)
        out.append(Obstacle("the object's support", box, eye, np.array([*centre[:2], top / 2])))
    if isinstance(obj.shape, CylinderShape):  # upright, as both simulators place it
        shape = coal.Cylinder(float(obj.shape.radius_m), float(obj.shape.height_m))
    else:
        shape = coal.Box(*(2 * half))
    out.append(Obstacle("the object", shape, eye, centre, tip_may_touch=True))
    return out


class RobotCollision:
    """One robot's collision shapes (its base pose from its Kinematics) and the pairs that
    count: link against link (not the same or neighbouring joints, not overlapping in the
    working mode: a URDF's neighbours often overlap by design) and link against every
    obstacle (the fingertip may touch an obstacle that says so; links fixed to the base are
    left out: they cannot move out of anything)."""

    def __init__(self, kin: Any, obstacles: Sequence[Obstacle] = ()) -> None:
        import pinocchio as pin

        self._pin = pin
        coal = _coal()
        self.kin = kin
        model = kin.model
        self.model, self.data = model, model.createData()
        geom = pin.buildGeomFromUrdfString(model, kin.robot.urdf_text, pin.COLLISION)
        for go in geom.geometryObjects:
            if isinstance(go.geometry, coal.BVHModelBase):  # a mesh: its convex hull
                go.geometry.buildConvexRepresentation(False)
                go.geometry = go.geometry.convex
        self.n_links = geom.ngeoms
        frames = model.frames
        self.link_names = [frames[go.parentFrame].name for go in geom.geometryObjects]
        ee = kin.robot.ee_frame
        tip = {
            k
            for k, go in enumerate(geom.geometryObjects)
            if go.parentFrame == ee or frames[go.parentFrame].parentFrame == ee
        }
        self.tip = tip
        parents = [model.parents[j] for j in range(model.njoints)]
        joint = [go.parentJoint for go in geom.geometryObjects]
        base_inv = pin.SE3(kin.base_R, kin.base_p).inverse()
        self.other_names: list[str] = []
        for ob in obstacles:
            pose = base_inv * pin.SE3(np.asarray(ob.rotation), np.asarray(ob.position_m, float))
            name = f"obstacle_{len(self.other_names)}"
            geom.addGeometryObject(pin.GeometryObject(name, 0, pose, ob.shape))
            self.other_names.append(ob.name)
        self.geom = geom
        # self pairs: apart in the working mode (the IK's seed, closure solved)
        candidates = []
        for a in range(self.n_links):
            for b in range(a + 1, self.n_links):
                ja, jb = joint[a], joint[b]
                if ja == jb or parents[ja] == jb or parents[jb] == ja:
                    continue
                candidates.append((a, b))
        seed, _ = kin.full_q(kin.robot.seed[kin.act])
        self._set_pairs(candidates)
        apart = [
            pair
            for pair, d in zip(candidates, self._distances(seed), strict=True)
            if d > -PENETRATION_TOL_M
        ]
        pairs = list(apart)
        for k, ob in enumerate(obstacles):
            for a in range(self.n_links):
                if joint[a] == 0 or (ob.tip_may_touch and a in tip):
                    continue
                pairs.append((a, self.n_links + k))
        self._set_pairs(pairs)

    def _set_pairs(self, pairs: list[tuple[int, int]]) -> None:
        pin = self._pin
        self.geom.removeAllCollisionPairs()
        for a, b in pairs:
            self.geom.addCollisionPair(pin.CollisionPair(a, b))
        self.pairs = pairs
        self.gdata = pin.GeometryData(self.geom)

    def _distances(self, q: np.ndarray) -> list[float]:
        """Signed distance of every pair at full configuration q (m; < 0: penetration)."""
        self._pin.computeDistances(self.model, self.data, self.geom, self.gdata, q)
        return [r.min_distance for r in self.gdata.distanceResults]

    def _name(self, k: int) -> str:
        if k < self.n_links:
            return f"link '{self.link_names[k]}'"
        return self.other_names[k - self.n_links]

    def penetrations(self, q: np.ndarray) -> list[Penetration]:
        """What overlaps at full configuration q (deeper than PENETRATION_TOL_M), deepest
        first."""
        found = [
            Penetration(self.link_names[a], self._name(b), -d)
            for (a, b), d in zip(self.pairs, self._distances(q), strict=True)
            if d < -PENETRATION_TOL_M
        ]
        return sorted(found, key=lambda p: -p.depth_m)

    def as_obstacles(self, q: np.ndarray, robot: str) -> list[Obstacle]:
        """This robot's links at full configuration q, as world obstacles for another
        robot (named "<robot>'s link '<link>'")."""
        pin = self._pin
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata, q)
        R, p = self.kin.base_R, self.kin.base_p
        out = []
        for k in range(self.n_links):
            place = self.gdata.oMg[k]
            out.append(
                Obstacle(
                    f"{robot}'s link '{self.link_names[k]}'",
                    self.geom.geometryObjects[k].geometry,
                    R @ place.rotation,
                    p + R @ place.translation,
                )
            )
        return out

    def hidden_tip(self, q: np.ndarray) -> list[str]:
        """Links of the fingertip's own joint whose shape holds the tip's leading point (centre
        + radius along the tool axis) at full configuration q: they, not the tip, meet the
        object first, so the force sensor sees nothing."""
        pin, coal = self._pin, _coal()
        spec = self.kin.robot.spec
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata, q)
        ee = pin.updateFramePlacement(self.model, self.data, self.kin.robot.ee_frame)
        lead = ee.act(spec.tip_radius_m * np.asarray(spec.tool_axis, float))
        probe = coal.Sphere(1e-4)
        try:
            transform = coal.Transform3s
        except AttributeError:  # hpp-fcl (older pin wheels) calls it Transform3f
            transform = coal.Transform3f
        at = transform(np.eye(3), lead)
        joint = self.model.frames[self.kin.robot.ee_frame].parentJoint
        out = []
        for k in range(self.n_links):
            go = self.geom.geometryObjects[k]
            if k in self.tip or go.parentJoint != joint:
                continue
            place = self.gdata.oMg[k]
            req, res = coal.DistanceRequest(), coal.DistanceResult()
            shape_at = transform(place.rotation, place.translation)
            if coal.distance(probe, at, go.geometry, shape_at, req, res) < 0:
                out.append(self.link_names[k])
        return sorted(set(out))
