"""A Pinocchio model as the native kernel's kinematic tree, and numpy views of C structures.

Pinocchio has already merged the URDF's fixed joints into frame placements, so the tree holds
its 1-DOF joints (revolute, prismatic, continuous; about a coordinate or any unit axis) with
their placements in the parent joint's frame, and every frame with its placement on its joint.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coopgrasp.native import core

#: Pinocchio joint model -> (kind, axis); kinds as in kernel.h
_REVOLUTE, _PRISMATIC, _CONTINUOUS = 0, 1, 2
_AXIS = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


class Unsupported(ValueError):
    """The model (or a component) has something the native path does not do: use Python."""


class Struct:
    """A C structure in a bytearray, its double fields as numpy views by name."""

    def __init__(self, kind: str) -> None:
        layout = core().layout()
        self.fields: dict[str, tuple[int, int]] = layout[kind]
        self.buf = bytearray(layout[f"{kind}_bytes"])
        self.doubles = np.frombuffer(self.buf, np.float64, len(self.buf) // 8)
        self.limits = layout

    def __getitem__(self, name: str) -> np.ndarray:
        """The field as a flat float64 view (write through it)."""
        off, n = self.fields[name]
        return self.doubles[off : off + n]

    def __setitem__(self, name: str, value: Any) -> None:
        view = self[name]
        value = np.asarray(value, float).ravel()
        if value.size > view.size:
            raise Unsupported(f"{name}: {value.size} values, room for {view.size}")
        view[: value.size] = value

    def get(self, name: str) -> float:
        """A scalar field."""
        return float(self.doubles[self.fields[name][0]])


def _joint_kind(joint: Any) -> tuple[int, tuple[float, float, float]]:
    short = joint.shortname()
    prefix = "JointModel"
    name = short[len(prefix) :] if short.startswith(prefix) else short
    if name in ("RX", "RY", "RZ"):
        return _REVOLUTE, _AXIS[name[1]]
    if name in ("PX", "PY", "PZ"):
        return _PRISMATIC, _AXIS[name[1]]
    if name in ("RUBX", "RUBY", "RUBZ"):
        return _CONTINUOUS, _AXIS[name[3]]
    kinds = {
        "RevoluteUnaligned": _REVOLUTE,
        "PrismaticUnaligned": _PRISMATIC,
        "RevoluteUnboundedUnaligned": _CONTINUOUS,
    }
    if name not in kinds:
        raise Unsupported(f"joint model {short} is not in the native kinematics")
    # the axis from the motion subspace S (not every joint type exposes `axis` in Python):
    # linear rows for a prismatic joint, angular rows for a revolute one; S does not depend on q
    q = np.zeros(joint.idx_q + joint.nq)
    q[joint.idx_q] = 1.0  # (cos, sin) = (1, 0) for a continuous joint
    data = joint.createData()
    joint.calc(data, q)
    s = np.asarray(data.S).ravel()
    axis = s[:3] if kinds[name] == _PRISMATIC else s[3:6]
    return kinds[name], (float(axis[0]), float(axis[1]), float(axis[2]))


def fill_tree(s: Struct, model: Any) -> None:
    """Write a Pinocchio model's joints and frames into the `tree_*` fields of a channel."""
    lim = s.limits
    nj = model.njoints - 1
    if nj > lim["MAXJ"] or model.nq > lim["MAXQ"] or len(model.frames) > lim["MAXF"]:
        raise Unsupported(f"model too large for the native tree ({nj} joints, nq {model.nq})")
    parent, kind, idx_q, idx_v = (np.zeros(nj) for _ in range(4))
    axis, rot, pos = np.zeros((nj, 3)), np.zeros((nj, 9)), np.zeros((nj, 3))
    for jid in range(1, model.njoints):
        j = jid - 1
        joint = model.joints[jid]
        kind[j], axis[j] = _joint_kind(joint)
        parent[j] = model.parents[jid] - 1
        idx_q[j], idx_v[j] = joint.idx_q, joint.idx_v
        placement = model.jointPlacements[jid]
        rot[j] = np.asarray(placement.rotation).ravel()
        pos[j] = placement.translation
    nf = len(model.frames)
    fparent, frot, fpos = np.zeros(nf), np.zeros((nf, 9)), np.zeros((nf, 3))
    for f, frame in enumerate(model.frames):
        fparent[f] = frame.parentJoint - 1
        frot[f] = np.asarray(frame.placement.rotation).ravel()
        fpos[f] = frame.placement.translation
    s["tree_njoints"], s["tree_nq"], s["tree_nv"], s["tree_nframes"] = nj, model.nq, model.nv, nf
    for name, value in (
        ("tree_parent", parent),
        ("tree_kind", kind),
        ("tree_idx_q", idx_q),
        ("tree_idx_v", idx_v),
        ("tree_fparent", fparent),
    ):
        s[name] = value
    # 2-D fields are padded to their maximum rows: write row by row
    for name, value, width in (
        ("tree_axis", axis, 3),
        ("tree_R", rot, 9),
        ("tree_p", pos, 3),
        ("tree_fR", frot, 9),
        ("tree_fp", fpos, 3),
    ):
        s[name][: value.size] = value.ravel()
        assert s[name].size % width == 0


class Tree:
    """The native kinematic tree of a Pinocchio model, for FK and Jacobians of every frame."""

    def __init__(self, model: Any) -> None:
        self.struct = Struct("channel")
        fill_tree(self.struct, model)
        self.nframes = len(model.frames)
        self.nv = model.nv
        self._frames = np.zeros(12 * self.nframes)
        self._jac = np.zeros(6 * self.nv * self.nframes)

    def frames(self, q: np.ndarray, jacobians: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Every frame's placement (nframes x 12: rotation row-major, then position; root frame,
        m) and LOCAL_WORLD_ALIGNED Jacobian (nframes x 6 x nv; linear rows first) at q."""
        core().tree_fk(
            self.struct.buf,
            np.ascontiguousarray(q, float),
            self._frames,
            self._jac if jacobians else None,
        )
        return (
            self._frames.reshape(self.nframes, 12),
            self._jac.reshape(self.nframes, 6, self.nv),
        )
