"""/tf of many ticks in one compiled call: closure solve, forward kinematics and the parent ->
child transform of each movable joint, for the log writer (recording/recorder.py's _RobotTf is
the reference)."""

from __future__ import annotations

from typing import Any

import numpy as np

from coopgrasp.native import core
from coopgrasp.native.tree import Struct, fill_tree


class NativeTf:
    """Transforms parent -> child of frame pairs of one robot, from its actuated q."""

    def __init__(self, kin: Any, pairs: list[tuple[int, int]]) -> None:
        """`kin`: the robot's Kinematics (warm start: its current full q); `pairs`: frame ids
        (parent, child)."""
        s = Struct("channel")
        fill_tree(s, kin.model)
        s["n_act"], s["act"] = kin.n_actuated, kin.act
        s["n_pas"], s["pas"] = len(kin.pas), kin.pas
        s["lower"], s["upper"] = kin.robot.lower, kin.robot.upper
        s["tol"], s["max_iter"] = kin.tol, kin.max_iter
        closures = kin.robot.closures
        if len(closures) > s.limits["MAXC"]:
            from coopgrasp.native.tree import Unsupported

            raise Unsupported("too many loop closures for the native path")
        s["n_closure"] = len(closures)
        for c, cl in enumerate(closures):
            s["cl_a"][c], s["cl_b"][c], s["cl_n"][c] = cl.frame_a, cl.frame_b, len(cl.axes)
            s["cl_axes"][3 * c : 3 * c + len(cl.axes)] = cl.axes
        self.struct = s
        self.q0 = np.array(kin.q, float)
        self.pairs = np.array(pairs, float).ravel()
        self.n_pairs = len(pairs)
        self.n_act = kin.n_actuated

    def transforms(self, q_act: np.ndarray) -> np.ndarray:
        """(ticks x pairs x 7): translation (m), quaternion x y z w, for rows of actuated q."""
        q = np.ascontiguousarray(q_act, float).reshape(-1, self.n_act)
        out = np.empty((len(q), self.n_pairs, 7))
        core().tf_batch(self.struct.buf, self.q0, q.ravel(), self.pairs, out.reshape(-1))
        return out
