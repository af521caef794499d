"""Preallocated per-tick sample buffers: the loop writes rows, nothing else happens per tick.

The arrays live in one block of memory, laid out by `_offsets`: by default a private one, or a
shared file mapping (`History.shared`) that the recorder's writer process and the live view map
too, so the loop hands samples over without copying or pickling anything.

A History holds every tick of the run (`rows == n_ticks`, the default: what the Python API and
the tests read after a run), or is a ring of its last `rows` ticks (`ring`): tick k lives in row
`k % rows`, so memory does not grow with the run's length. A ring is for runs whose log keeps
the data (the writer drains it, at most two flush periods behind: recording/process.py) and
whose end-of-run numbers are computed as the rows go by (analysis/digest.py).

Reading it: `count` is the number of ticks written so far, and ticks [first, count) are held,
at rows `slot(k)`; `segments(a, b)` gives ticks [a, b) as contiguous row slices, `take(array,
a, b)` them in tick order. In a History that holds the whole run, row k is tick k. Another
process that maps it (the live view) reads `derived` instead of `count`: the ticks finished,
gap and separation included, kept in the shared block (updated once a flush period).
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

    n_ticks: int  # ticks of the run
    robot_names: tuple[str, ...]
    joints: tuple[int, ...]  # measured joints per robot
    targets: tuple[int, ...]  # motion-target joints per robot
    rows: int = 0  # rows held: a ring of the last `rows` ticks (0: every tick of the run)

    @property
    def held(self) -> int:
        """Rows allocated per signal."""
        return self.rows if 0 < self.rows < self.n_ticks else self.n_ticks


def _fields(s: HistoryShape) -> list[tuple[str, tuple[int, ...], type]]:
    t, n = s.held, len(s.robot_names)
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
    """Every logged signal of a run, one row per tick, allocated once before the loop (all
    the run's ticks, or a ring of the last `rows`)."""

    def __init__(
        self,
        n_ticks: int,
        robot_names: list[str],
        joints: list[int] | None = None,
        targets: list[int] | None = None,
        buffer: memoryview | mmap.mmap | None = None,
        rows: int = 0,
    ) -> None:
        n = len(robot_names)
        self.shape = HistoryShape(
            n_ticks,
            tuple(robot_names),
            tuple(joints or [0] * n),
            tuple(targets or [0] * n),
            rows if 0 < rows < n_ticks else 0,
        )
        self.robot_names = robot_names
        self.capacity = n_ticks  # ticks of the run (the loop's length)
        self.n_ticks = n_ticks
        self.rows = self.shape.held  # rows held per signal
        self.ring = self.rows < n_ticks  # only the last `rows` ticks are kept
        self.count = 0  # ticks written so far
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

    @property
    def first(self) -> int:
        """The oldest tick still held (0 unless a ring has wrapped)."""
        return max(0, self.count - self.rows)

    def slot(self, k: int) -> int:
        """The row of tick k."""
        return k % self.rows

    def segments(self, start: int, stop: int) -> list[tuple[int, slice]]:
        """Ticks [start, stop) as (first tick, rows) pieces in tick order: one, or two where a
        ring wraps. Ticks no longer held (or not yet written) are the caller's business."""
        if stop - start > self.rows:
            raise ValueError(f"ticks {start}..{stop} exceed the {self.rows} rows held")
        out, k, rows = [], start, self.rows
        while k < stop:
            r = k % rows
            m = min(stop - k, rows - r)
            out.append((k, slice(r, r + m)))
            k += m
        return out

    def take(self, array: np.ndarray, start: int, stop: int) -> np.ndarray:
        """Ticks [start, stop) of one of this History's arrays, in tick order (a view when
        they are contiguous rows, else a copy)."""
        parts = [array[rows] for _, rows in self.segments(start, stop)]
        if len(parts) == 1:
            return parts[0]
        if not parts:
            return array[:0]
        return np.concatenate(parts)

    def clear_unreported(self) -> None:
        """Defaults of the signals only some backends write: identity orientation, no contact
        forces (NaN)."""
        self.object_quat[:] = (0.0, 0.0, 0.0, 1.0)
        self.contact_normal[:] = np.nan
        self.contact_tangential[:] = np.nan

    @property
    def cone_ratio(self) -> np.ndarray:
        """|f_t| / f_n of each robot's true contact per held tick (NaN without contact)."""
        a, b = self.first, self.count
        normal = self.take(self.contact_normal, a, b)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = self.take(self.contact_tangential, a, b) / normal
        ratio[~(normal > 0)] = np.nan
        return np.asarray(ratio)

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
        h = cls._over(shape, buf)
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
        return cls._over(shape, buf)

    @classmethod
    def _over(cls, shape: HistoryShape, buf: mmap.mmap) -> History:
        """A History of this shape over a mapped block."""
        return cls(
            shape.n_ticks,
            list(shape.robot_names),
            list(shape.joints),
            list(shape.targets),
            buf,
            shape.rows,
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
        """Tick k's experiment-wide signals, in row `slot(k)` (the robots' own columns are
        written there by their steps before this); the tick then counts as written. Its gap
        and separation come later, in bulk (`derive`)."""
        r = k % self.rows
        self.t_ns[r] = t_ns
        self.force[r] = forces_n
        self.x_d[r] = x_d
        self.x_c[r] = x_c
        self.object[r] = object_m
        self.count = k + 1

    @property
    def derived(self) -> int:
        """Ticks [0, derived) have their gap and separation (`derive`)."""
        return int(self._derived[0])

    def derive(self, stop: int, approach: np.ndarray, pair: tuple[int, int] | None) -> None:
        """Fill gap and separation of the written ticks up to `stop` not yet derived: from
        each row's end-effector positions X and object centre (world, m), vectorised over ticks
        (per tick they cost the loop more than the rest of its bookkeeping together).

        approach: each robot's unit approach axis (n, 3, world); pair: the opposing robots
        whose gaps add up to the separation H (None: no pair, H is NaN)."""
        a = max(self.derived, stop - self.rows)  # (a ring no longer holds older ticks)
        if stop <= a:
            return
        for _, rows in self.segments(a, stop):  # two pieces where a ring wraps
            rel = self.object[rows, None, :] - self.x[rows]
            gap = self.gap[rows]
            np.einsum("kij,ij->ki", rel, approach, out=gap)
            if pair is None:
                self.separation[rows] = np.nan
            else:
                i, j = pair
                np.add(gap[:, i], gap[:, j], out=self.separation[rows])
        self._derived[0] = stop

    @property
    def t_s(self) -> np.ndarray:
        """Time stamps of the held ticks in seconds (every written tick unless a ring)."""
        return np.asarray(self.take(self.t_ns, self.first, self.count) * 1e-9)
