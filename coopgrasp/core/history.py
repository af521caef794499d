"""Preallocated per-tick sample buffers: the loop writes rows, nothing else happens per tick.

The arrays live in one block of memory, laid out by `History.layout`: by default a private
one, or a shared file mapping (`History.shared`) that the recorder's writer process maps too,
so the loop hands samples to the writer without copying or pickling anything.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_ALIGN = 64  # every array starts on a cache line


@dataclass(frozen=True)
class HistoryShape:
    """Everything that fixes the layout of a History (what a writer process needs to map it)."""

    n_ticks: int
    robot_names: tuple[str, ...]
    joints: tuple[int, ...]  # measured joints per robot
    targets: tuple[int, ...]  # motion-target joints per robot


def _fields(s: HistoryShape) -> list[tuple[str, tuple[int, ...], type]]:
    t, n = s.n_ticks, len(s.robot_names)
    f64, i64 = np.float64, np.int64
    fields: list[tuple[str, tuple[int, ...], type]] = [
        ("t_ns", (t,), i64),
        ("x", (t, n, 3), f64),
        ("x_d", (t, n, 3), f64),
        ("x_c", (t, n, 3), f64),
        ("x_r", (t, n), f64),
        ("force", (t, n), f64),
        ("force_true", (t, n), f64),
        ("force_ref", (t, n), f64),
        ("error", (t, n), f64),
        ("object", (t, 3), f64),
        ("object_quat", (t, 4), f64),
        ("contact_normal", (t, n), f64),
        ("contact_tangential", (t, n), f64),
        ("gap", (t, n), f64),
        ("separation", (t,), f64),
        ("wall_ns", (t,), i64),
        ("busy_ns", (t,), i64),
        ("derived", (1,), i64),
    ]
    for i, j in enumerate(s.joints):
        fields += [(f"q.{i}", (t, j), f64), (f"dq.{i}", (t, j), f64), (f"tau.{i}", (t, j), f64)]
    for i, j in enumerate(s.targets):
        fields.append((f"q_d.{i}", (t, j), f64))
    return fields


def _offsets(s: HistoryShape) -> tuple[list[tuple[str, tuple[int, ...], type, int]], int]:
    out, offset = [], 0
    for name, shape, dtype in _fields(s):
        out.append((name, shape, dtype, offset))
        size = int(np.prod(shape)) * np.dtype(dtype).itemsize
        offset += -(-size // _ALIGN) * _ALIGN
    return out, max(offset, _ALIGN)


class History:
    """Every logged signal of a run, one row per tick, allocated once before the loop."""

    def __init__(
        self,
        n_ticks: int,
        robot_names: list[str],
        joints: list[int] | None = None,
        targets: list[int] | None = None,
        buffer: memoryview | mmap.mmap | None = None,
    ) -> None:
        n = len(robot_names)
        self.shape = HistoryShape(
            n_ticks, tuple(robot_names), tuple(joints or [0] * n), tuple(targets or [0] * n)
        )
        self.robot_names = robot_names
        self.capacity = n_ticks
        self.count = 0  # rows written so far
        layout, size = _offsets(self.shape)
        self.nbytes = size
        self._buffer = buffer if buffer is not None else bytearray(size)  # zeros
        self.shared_path: Path | None = None  # the mapped file, for a writer process
        self.shared_fd = -1  # its descriptor (passed to the writer process)
        arrays = {
            name: np.ndarray(shape, dtype, buffer=self._buffer, offset=offset)
            for name, shape, dtype, offset in layout
        }
        self.t_ns = arrays["t_ns"]  # tick time stamps (ns)
        self.x = arrays["x"]  # end-effector position X (world, m)
        self.x_d = arrays["x_d"]  # desired X_d
        self.x_c = arrays["x_c"]  # commanded X_c
        self.x_r = arrays["x_r"]  # admittance offset X_r along the approach (m)
        self.force = arrays["force"]  # measured force F (N)
        self.force_true = arrays["force_true"]  # true force (N)
        self.force_ref = arrays["force_ref"]  # F_r (N)
        self.error = arrays["error"]  # E = F_r - F (N)
        self.object = arrays["object"]  # true object centre (world, m)
        # true object orientation, unit quaternion (x, y, z, w) in the world frame; written
        # only by backends that report it (ReportsObjectPose), identity otherwise
        self.object_quat = arrays["object_quat"]
        # each robot's true tool contact with the object, normal (compressive) and tangential
        # (friction) force magnitudes (N); NaN where the backend does not report them
        self.contact_normal = arrays["contact_normal"]
        self.contact_tangential = arrays["contact_tangential"]
        if buffer is None:  # a fresh block (an attached one keeps what its maker wrote)
            self.clear_unreported()
        # per robot: its contact point's distance from the object's centre along its approach
        # (m; half the object's width when it just touches a centred object)
        self.gap = arrays["gap"]
        # H: gap_i + gap_j of the grasp's opposing pair, the fingertips' distance (m; NaN
        # without an opposing pair, e.g. one finger or three at 120 degrees)
        self.separation = arrays["separation"]
        # loop timing, wall clock (ns since the loop's start): when each tick began, and how
        # long its work took
        self.wall_ns = arrays["wall_ns"]
        self.busy_ns = arrays["busy_ns"]
        # rows whose gap and separation are filled in (`derive`), for readers in other processes
        self._derived = arrays["derived"]
        # per robot (joint counts differ): measured q, dq, tau and the motion's target q_d
        self.q = [arrays[f"q.{i}"] for i in range(n)]  # rad
        self.dq = [arrays[f"dq.{i}"] for i in range(n)]  # rad/s
        self.tau = [arrays[f"tau.{i}"] for i in range(n)]  # N*m
        self.q_d = [arrays[f"q_d.{i}"] for i in range(n)]  # rad

    def clear_unreported(self) -> None:
        """Defaults of the signals only some backends write: identity orientation, no contact
        forces (NaN)."""
        self.object_quat[:] = (0.0, 0.0, 0.0, 1.0)
        self.contact_normal[:] = np.nan
        self.contact_tangential[:] = np.nan

    @property
    def cone_ratio(self) -> np.ndarray:
        """|f_t| / f_n of each robot's true contact per written row (NaN without contact)."""
        n = self.count
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = self.contact_tangential[:n] / self.contact_normal[:n]
        ratio[~(self.contact_normal[:n] > 0)] = np.nan
        return ratio

    @classmethod
    def shared(cls, shape: HistoryShape, directory: str | None = None) -> History:
        """An empty History in memory another process can map (`attach` its `shared_path`).

        Linux: an anonymous memory file (memfd), passed to the writer as the open descriptor
        `shared_fd`; it has no name, so nothing outlives both processes. Elsewhere (or with a
        `directory`): a named file that `release` unlinks once the writer has mapped it."""
        size = _offsets(shape)[1]
        fd = -1
        name = ""
        if directory is None and hasattr(os, "memfd_create"):  # getattr-ok: the os module
            fd = os.memfd_create("coopgrasp-history")  # close-on-exec: passed by pass_fds
            name = f"/proc/self/fd/{fd}"
        else:
            base = directory or ("/dev/shm" if os.path.isdir("/dev/shm") else None)
            fd, name = tempfile.mkstemp(prefix="coopgrasp-history-", dir=base)
        try:
            os.ftruncate(fd, size)
            buf = mmap.mmap(fd, size)
        except BaseException:
            os.close(fd)
            if not name.startswith("/proc/"):
                os.unlink(name)
            raise
        h = cls(
            shape.n_ticks, list(shape.robot_names), list(shape.joints), list(shape.targets), buf
        )
        h.shared_path = Path(name)
        h.shared_fd = fd
        h.clear_unreported()
        return h

    @classmethod
    def attach(cls, shape: HistoryShape, path: Path) -> History:
        """Map a shared History made by `shared` in another process."""
        size = _offsets(shape)[1]
        with open(path, "r+b") as f:
            buf = mmap.mmap(f.fileno(), size)
        return cls(
            shape.n_ticks, list(shape.robot_names), list(shape.joints), list(shape.targets), buf
        )

    def release(self) -> None:
        """Drop this process's handle on the shared memory (its name, its descriptor): the
        mappings stay valid, and the memory goes with the last one. Safe to call twice."""
        if self.shared_path is not None:
            if not str(self.shared_path).startswith("/proc/"):
                with contextlib.suppress(FileNotFoundError):
                    self.shared_path.unlink()
            self.shared_path = None
        if self.shared_fd >= 0:
            with contextlib.suppress(OSError):
                os.close(self.shared_fd)
            self.shared_fd = -1

    def record(
        self,
        k: int,
        t_ns: int,
        forces_n: np.ndarray,
        x_d: np.ndarray,
        x_c: np.ndarray,
        object_m: np.ndarray,
    ) -> None:
        """Row k's experiment-wide signals (the robots' own rows are written by their steps
        before this); the row then counts as written. Its gap and separation come later, in
        bulk (`derive`)."""
        self.t_ns[k] = t_ns
        self.force[k] = forces_n
        self.x_d[k] = x_d
        self.x_c[k] = x_c
        self.object[k] = object_m
        self.count = k + 1

    @property
    def derived(self) -> int:
        """Rows [0, derived) have their gap and separation (`derive`)."""
        return int(self._derived[0])

    def derive(self, stop: int, approach: np.ndarray, pair: tuple[int, int] | None) -> None:
        """Fill gap and separation of the written rows up to `stop` not yet derived: from each
        row's end-effector positions X and object centre (world, m), vectorised over ticks
        (per tick they cost the loop more than the rest of its bookkeeping together).

        approach: each robot's unit approach axis (n, 3, world); pair: the opposing robots
        whose gaps add up to the separation H (None: no pair, H is NaN)."""
        a = self.derived
        if stop <= a:
            return
        rel = self.object[a:stop, None, :] - self.x[a:stop]
        gap = self.gap[a:stop]
        np.einsum("kij,ij->ki", rel, approach, out=gap)
        if pair is None:
            self.separation[a:stop] = np.nan
        else:
            i, j = pair
            np.add(gap[:, i], gap[:, j], out=self.separation[a:stop])
        self._derived[0] = stop

    @property
    def t_s(self) -> np.ndarray:
        """Time stamps of the written rows in seconds."""
        return self.t_ns[: self.count] * 1e-9
