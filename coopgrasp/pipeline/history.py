"""Preallocated per-tick sample buffers: the loop writes rows, nothing else happens per tick."""

from __future__ import annotations

import numpy as np


class History:
    """Every logged signal of a run, one row per tick, allocated once before the loop."""

    def __init__(
        self,
        n_ticks: int,
        robot_names: list[str],
        joints: list[int] | None = None,
        targets: list[int] | None = None,
    ) -> None:
        n = len(robot_names)
        joints = joints or [0] * n
        targets = targets or [0] * n
        self.robot_names = robot_names
        self.capacity = n_ticks
        self.count = 0  # rows written so far
        self.t_ns = np.zeros(n_ticks, np.int64)
        self.x = np.zeros((n_ticks, n, 3))  # end-effector position X (world, m)
        self.x_d = np.zeros((n_ticks, n, 3))  # desired X_d
        self.x_c = np.zeros((n_ticks, n, 3))  # commanded X_c
        self.x_r = np.zeros((n_ticks, n))  # admittance offset X_r along the approach (m)
        self.force = np.zeros((n_ticks, n))  # measured force F (N)
        self.force_true = np.zeros((n_ticks, n))  # true force (N)
        self.force_ref = np.zeros((n_ticks, n))  # F_r (N)
        self.error = np.zeros((n_ticks, n))  # E = F_r - F (N)
        self.object = np.zeros((n_ticks, 3))  # true object centre (world, m)
        self.separation = np.zeros(n_ticks)  # H: fingertip distance along the grasp axis (m)
        # per robot (joint counts differ): measured q, dq, tau and the motion's target q_d
        self.q = [np.zeros((n_ticks, j)) for j in joints]  # rad
        self.dq = [np.zeros((n_ticks, j)) for j in joints]  # rad/s
        self.tau = [np.zeros((n_ticks, j)) for j in joints]  # N*m
        self.q_d = [np.zeros((n_ticks, j)) for j in targets]  # rad

    @property
    def t_s(self) -> np.ndarray:
        """Time stamps of the written rows in seconds."""
        return self.t_ns[: self.count] * 1e-9
