"""/tf and /tf_static of one robot: its URDF tree's parent -> child transforms by Pinocchio FK."""

from __future__ import annotations

from typing import Any

import numpy as np

from coopgrasp.recording.urdf import prefixed_urdf


class RobotTf:
    """Parent -> child transforms of one robot's URDF tree from Pinocchio FK."""

    def __init__(self, robot: Any, urdf_text: str) -> None:
        import pinocchio as pin

        from coopgrasp.robots.kinematics import Kinematics
        from coopgrasp.robots.model import load_robot_model

        self.pin = pin
        self.robot = robot
        # its own model and Kinematics: this runs in the writer (a thread or a process) while
        # the control loop solves IK with the robot's
        self.kin = Kinematics(
            load_robot_model(robot.spec), robot.base_position_m, robot.base_rpy_rad
        )
        self.description, joints = prefixed_urdf(urdf_text, robot.name)
        model = self.kin.model
        self.frame = {f.name: i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY}
        self.movable = [(p, c) for _, t, p, c in joints if t != "fixed"]
        self.fixed = [(p, c) for _, t, p, c in joints if t == "fixed"]
        children = {c for _, _, _, c in joints}
        self.root = next(
            (p for _, _, p, _ in joints if p not in children), next(iter(self.frame), "base_link")
        )
        self.data = model.createData()
        self.native = None  # the compiled batch (coopgrasp/native/tf.py), when it is built
        from coopgrasp import native

        if native.available():
            from coopgrasp.native.tf import NativeTf
            from coopgrasp.native.tree import Unsupported

            pairs = [(self.frame[p], self.frame[c]) for p, c in self.movable]
            try:
                self.native = NativeTf(self.kin, pairs)
            except Unsupported:  # e.g. mimic joints: Pinocchio's FK writes this robot's /tf
                self.native = None

    def _relative(
        self, q: np.ndarray, pairs: list[tuple[str, str]]
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        pin = self.pin
        model = self.kin.model
        pin.framesForwardKinematics(model, self.data, q)
        out = []
        for parent, child in pairs:
            rel = self.data.oMf[self.frame[parent]].actInv(self.data.oMf[self.frame[child]])
            out.append((np.array(rel.translation), np.array(pin.Quaternion(rel.rotation).coeffs())))
        return out

    def static(self) -> list[dict]:
        """world -> base and every fixed joint (at home)."""
        pin = self.pin
        R = pin.rpy.rpyToMatrix(*self.robot.base_rpy_rad)
        base_q = pin.Quaternion(R).coeffs()
        name = self.robot.name
        out = [transform("world", f"{name}/{self.root}", self.robot.base_position_m, base_q)]
        for (p, c), (t, q) in zip(
            self.fixed, self._relative(self.kin.home_q, self.fixed), strict=True
        ):
            out.append(transform(f"{name}/{p}", f"{name}/{c}", t, q))
        return out

    def prototype(self) -> list[dict]:
        """The /tf entries of this robot (movable joints), for the fixed layout."""
        name = self.robot.name
        return [
            {"header": {"frame_id": f"{name}/{p}"}, "child_frame_id": f"{name}/{c}"}
            for p, c in self.movable
        ]

    def batch_columns(self, q_rows: np.ndarray, offset: int, cols: dict[str, Any]) -> None:
        """This robot's movable-joint transforms of many ticks (rows of actuated q) as
        columns: one compiled call when the native path is built, else `columns` per tick."""
        if self.native is None:
            for q_act in q_rows:
                self.columns(q_act, offset, cols)
            return
        out = self.native.transforms(q_rows)
        for j in range(len(self.movable)):
            base = f"transforms.{offset + j}.transform."
            for a, axis in enumerate("xyz"):
                cols[f"{base}translation.{axis}"] = out[:, j, a]
            for a, axis in enumerate("xyzw"):
                cols[f"{base}rotation.{axis}"] = out[:, j, 3 + a]

    def columns(self, q_act: np.ndarray, offset: int, cols: dict[str, list[float]]) -> None:
        """Append this tick's movable-joint transforms (from actuated q) to the column lists."""
        q, _ = self.kin.full_q(q_act)
        for j, (t, quat) in enumerate(self._relative(q, self.movable)):
            base = f"transforms.{offset + j}.transform."
            for a, v in zip("xyz", t, strict=True):
                cols[f"{base}translation.{a}"].append(v)
            for a, v in zip("xyzw", quat, strict=True):
                cols[f"{base}rotation.{a}"].append(v)


def transform(parent: str, child: str, t: Any, q: Any) -> dict:
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": {"x": float(t[0]), "y": float(t[1]), "z": float(t[2])},
            "rotation": {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])},
        },
    }
