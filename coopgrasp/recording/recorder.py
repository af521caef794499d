"""Turns the run's sample buffers into log messages, off the control loop.

`LogCore` encodes every History row written since the previous flush in one vectorised batch
per topic, writes them in time order, closes the MCAP chunk and flushes the file, so a crash
loses at most one flush period. It runs in a writer process (recording/process.py) or a writer
thread (recording/thread.py); errors of the writer (a full disk) surface at the next call from
the loop as `RecorderError`. Topic names: recording/topics.py; /tf: recording/tf.py.
"""

from __future__ import annotations

import json
import platform
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp import __version__
from coopgrasp.core.history import History
from coopgrasp.core.records import EventRecord
from coopgrasp.recording.cdr import FixedLayout
from coopgrasp.recording.tf import RobotTf, transform
from coopgrasp.recording.topics import (
    CONTACT_LEAF,
    CONTROLLER_STATE,
    DIAGNOSTICS,
    EVENTS,
    GRASP,
    GRASP_TOPIC,
    JOINT_STATE,
    LOOP_TIMING,
    LOOP_TIMING_TOPIC,
    OBJECT_POSE,
    POSE,
    STRING,
    TF,
    TF_STATIC,
    TF_TOPIC,
    WORLD,
    WRENCH,
    robot_topic,
)
from coopgrasp.recording.writer import LogWriter


class RecorderError(RuntimeError):
    """The log could not be written (e.g. a full disk); the run must stop safely."""


@dataclass(frozen=True)
class RobotLog:
    """What the recorder needs to know about one robot."""

    name: str  # robot name (topic and frame prefix)
    joint_names: list[str]  # actuated joints, in q order
    spec: Any  # the robot's RobotSpec (None: a point end effector, no tf)
    base_position_m: tuple[float, float, float]
    base_rpy_rad: tuple[float, float, float]
    # world direction the finger pushes into the object: the z axis of its `<robot>/sensor` frame
    approach: tuple[float, float, float] = (0.0, 0.0, 1.0)


def sensor_rotation(approach: tuple[float, float, float]) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of the shortest rotation taking world z to `approach`."""
    a = np.asarray(approach, float)
    a = a / np.linalg.norm(a)
    if a[2] < -1.0 + 1e-12:  # opposite: half a turn about x
        return (1.0, 0.0, 0.0, 0.0)
    q = np.array([-a[1], a[0], 0.0, 1.0 + a[2]])  # (z x a, 1 + z . a), then normalised
    q /= np.linalg.norm(q)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def _stamp(t_ns: int) -> dict:
    return {"sec": int(t_ns // 1_000_000_000), "nanosec": int(t_ns % 1_000_000_000)}


def _stamps(prefix: str, t_ns: np.ndarray) -> dict[str, np.ndarray]:
    return {
        f"{prefix}stamp.sec": t_ns // 1_000_000_000,
        f"{prefix}stamp.nanosec": t_ns % 1_000_000_000,
    }


def git_revision() -> str:
    """The git revision of the coopgrasp checkout, if it is one ('' otherwise)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=2,
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


class LogCore:
    """Writes one run's log (docs/design.md section 4, docs/log-format.md) from a History.

    Not thread-aware: `Recorder` runs it in a writer thread, `ProcessRecorder`
    (recording/process.py) in a writer process.
    """

    def __init__(
        self,
        path: Path,
        history: History,
        *,
        experiment_name: str,
        resolved_yaml: str,
        seed: int,
        backend: str,
        chunk_size: int,
        compression: str,
        grasp_width_m: float | None,
        robots: list[RobotLog],
        rate_hz: float,
        tf_rate_hz: float,
        attachments: dict[str, bytes] | None = None,
        simulated: bool = True,
        wall_clock: bool = False,
        control_path: str = "python",
        native_build: str = "",
        true_contacts: bool = False,
    ) -> None:
        self.history = history
        self.rate_hz = rate_hz
        self.wall_clock = wall_clock
        self.true_contacts = true_contacts  # log each robot's true contact (the backend has it)
        self.control_path, self.native_build = control_path, native_build  # for the metadata
        try:
            self.writer = LogWriter(path, chunk_size=chunk_size, compression=compression)
        except FileExistsError as exc:
            raise RecorderError(
                f"cannot write the log {path}: {exc.filename} exists (a run writing it now, or "
                "one that died before its first flush: then no tick of it was written; "
                "delete it)"
            ) from exc
        try:  # the header, on disk (see _describe)
            attachments = attachments or {}
            self._start(
                robots, grasp_width_m, rate_hz, tf_rate_hz, simulated, wall_clock, attachments
            )
            self._describe(experiment_name, seed, backend, robots, resolved_yaml, attachments)
        except BaseException:
            self.writer.abandon()  # never flushed: the .partial goes too
            raise

    def _start(
        self,
        robots: list[RobotLog],
        grasp_width_m: float | None,
        rate_hz: float,
        tf_rate_hz: float,
        simulated: bool,
        wall_clock: bool,
        attachments: dict[str, bytes],
    ) -> None:
        """The channels of every per-tick topic."""
        self.path = self.writer.path
        self.done = 0  # ticks written
        self._tick0 = 0  # the first tick of the segment being encoded
        self._timing_kept = 0  # ticks whose loop timing is kept (wall-clock runs)
        self._wall: list[np.ndarray] = []
        self._busy: list[np.ndarray] = []
        self._due: list[np.ndarray] = []  # the ticks' t_ns: their periods' deadlines
        self.width = grasp_width_m
        self.tf_every = max(1, int(round(rate_hz / tf_rate_hz)))
        # (channel id, layout, columns(rows) -> dict) per per-tick topic, in write order
        self.streams: list[tuple[int, FixedLayout, Any]] = []
        self.tfs: list[tuple[int, RobotTf]] = []
        self.robot_logs = robots
        # the rotation taking z to each robot's approach: its sensor frame's (constant)
        self.sensor_quat = [sensor_rotation(r.approach) for r in robots]
        for i, robot in enumerate(robots):
            self._robot_streams(i, robot, simulated, attachments.get(f"{robot.name}.urdf"))
        self._experiment_streams(grasp_width_m is not None, wall_clock)

    def _stream(self, topic: str, msg_type: str, layout: FixedLayout, columns: Any) -> None:
        self.streams.append((self.writer.channel(topic, msg_type), layout, columns))

    def _robot_streams(self, i: int, robot: RobotLog, simulated: bool, urdf: bytes | None) -> None:
        """Robot i's per-tick topics, and its /tf if it has a URDF and measured joints."""
        h, name = self.history, robot.name
        state = FixedLayout(CONTROLLER_STATE, WORLD)
        self._stream(robot_topic(name, "controller_state"), CONTROLLER_STATE, state, self._state(i))
        sensor = FixedLayout(WRENCH, {"header": {"frame_id": f"{name}/sensor"}})
        self._stream(robot_topic(name, "force"), WRENCH, sensor, self._wrench(h.force, i))
        if simulated:
            true = self._wrench(h.force_true, i)
            self._stream(robot_topic(name, "force_true"), WRENCH, sensor, true)
        if self.true_contacts:  # the contact's normal and friction force (docs/log-format.md)
            contact = FixedLayout(WRENCH, {"header": {"frame_id": f"{name}/contact"}})
            self._stream(robot_topic(name, CONTACT_LEAF), WRENCH, contact, self._contact(i))
        names = [f"{name}/{j}" for j in robot.joint_names]
        if h.q[i].shape[1]:
            arrays = {"position": h.q[i], "velocity": h.dq[i], "effort": h.tau[i]}
            self._joint_stream(robot_topic(name, "joint_states"), names, arrays)
        if h.q_d[i].shape[1]:
            command = {"position": h.q_d[i]}
            self._joint_stream(robot_topic(name, "joint_command"), names, command)
        if robot.spec is not None and urdf is not None and h.q[i].shape[1]:
            self.tfs.append((i, RobotTf(robot, urdf.decode())))

    def _experiment_streams(self, grasp: bool, wall_clock: bool) -> None:
        """The object's pose, H against W, loop timing, events and /tf."""
        self._stream(OBJECT_POSE, POSE, FixedLayout(POSE, WORLD), self._pose)
        if grasp:
            self._stream(GRASP_TOPIC, GRASP, FixedLayout(GRASP, WORLD), self._grasp)
        if wall_clock:
            layout = FixedLayout(LOOP_TIMING, WORLD)
            self._stream(LOOP_TIMING_TOPIC, LOOP_TIMING, layout, self._timing)
        self.writer.channel(EVENTS, DIAGNOSTICS)
        tf_proto = [e for _, rtf in self.tfs for e in rtf.prototype()]
        tf_proto.append({"header": {"frame_id": "world"}, "child_frame_id": "object"})
        # the frames the force topics are in, so Foxglove and RViz can draw the wrenches
        tf_proto.extend(
            {"header": {"frame_id": "world"}, "child_frame_id": f"{r.name}/sensor"}
            for r in self.robot_logs
        )
        self.tf_layout = FixedLayout(TF, {"transforms": tf_proto})
        self.tf_channel = self.writer.channel(TF_TOPIC, TF)

    def _describe(
        self,
        experiment_name: str,
        seed: int,
        backend: str,
        robots: list[RobotLog],
        resolved_yaml: str,
        attachments: dict[str, bytes],
    ) -> None:
        """What made the log: metadata, the resolved YAML and the URDFs, robot descriptions and
        /tf_static."""
        w = self.writer
        w.metadata(
            "coopgrasp",
            {
                "version": __version__,
                "git_revision": git_revision(),
                "experiment": experiment_name,
                "seed": str(seed),
                "backend": backend,
                "start_time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "robots": json.dumps([r.name for r in robots]),
                "rate_hz": f"{self.rate_hz:g}",
                "tf_rate_hz": f"{self.rate_hz / self.tf_every:g}",
                "python": platform.python_version(),
                "control_path": self.control_path,  # native, python or mixed (per robot)
                "native_build": self.native_build,  # the native sources' hash ('' if none ran)
            },
        )
        w.attach("experiment.yaml", "application/yaml", resolved_yaml.encode())
        for name, data in attachments.items():
            w.attach(name, "application/xml", data)
        static = []
        for _, rtf in self.tfs:
            topic = robot_topic(rtf.robot.name, "robot_description")
            w.channel(topic, STRING)
            w.write(topic, {"data": rtf.description}, 0)
            static.extend(rtf.static())
        for r in robots:  # the contact wrench's frame: at the sensor, z the contact normal
            static.append(
                transform(f"{r.name}/sensor", f"{r.name}/contact", (0, 0, 0), (0, 0, 0, 1))
            )
        w.channel(TF_STATIC, TF)
        w.write(TF_STATIC, {"transforms": static}, 0)
        # on disk before the loop starts: a disk that cannot take the header stops the run
        # before its first tick, and from here the file has its final name
        w.flush()

    # --- columns of each topic (rows: a slice of the history) ------------------------------

    def _state(self, i: int):
        h = self.history

        def cols(rows: slice) -> dict[str, Any]:
            out: dict[str, Any] = {
                "force_ref_n": h.force_ref[rows, i],
                "force_n": h.force[rows, i],
                "force_true_n": h.force_true[rows, i],
                "force_error_n": h.error[rows, i],
                "offset_m": h.x_r[rows, i],
            }
            for field_name, arr in (("desired", h.x_d), ("commanded", h.x_c), ("actual", h.x)):
                for j, axis in enumerate("xyz"):
                    out[f"{field_name}.{axis}"] = arr[rows, i, j]
            return out

        return cols

    @staticmethod
    def _wrench(source: np.ndarray, i: int):
        return lambda rows: {"wrench.force.z": source[rows, i]}

    def _contact(self, i: int):
        h = self.history
        return lambda rows: {
            "wrench.force.z": h.contact_normal[rows, i],
            "wrench.force.x": h.contact_tangential[rows, i],
        }

    def _joint_stream(self, topic: str, names: list[str], arrays: dict[str, np.ndarray]) -> None:
        """A JointState topic whose position / velocity / effort come from history arrays
        (a field without an array stays empty)."""
        proto = {"header": {"frame_id": ""}, "name": names}
        for field_name in ("position", "velocity", "effort"):
            proto[field_name] = [0] * arrays[field_name].shape[1] if field_name in arrays else []

        def cols(rows: slice) -> dict[str, Any]:
            return {
                f"{field_name}.{j}": arr[rows, j]
                for field_name, arr in arrays.items()
                for j in range(arr.shape[1])
            }

        cid = self.writer.channel(topic, JOINT_STATE)
        self.streams.append((cid, FixedLayout(JOINT_STATE, proto), cols))

    def _pose(self, rows: slice) -> dict[str, Any]:
        obj = self.history.object[rows]
        cols: dict[str, Any] = {f"pose.position.{a}": obj[:, j] for j, a in enumerate("xyz")}
        quat = self.history.object_quat[rows]
        for j, a in enumerate("xyzw"):
            cols[f"pose.orientation.{a}"] = quat[:, j]
        return cols

    def _timing(self, rows: slice) -> dict[str, Any]:
        h = self.history
        wall = h.wall_ns[rows].astype(np.float64)
        due = h.t_ns[rows]  # each tick's period's deadline (WallClock: skipped ones leave gaps)
        start = self._tick0  # the tick of rows.start
        period_ns = 1e9 / self.rate_hz
        before = h.slot(start - 1)
        previous = h.wall_ns[before] if start > 0 else wall[0] - period_ns
        previous_due = h.t_ns[before] if start > 0 else due[0] - period_ns
        period = np.diff(wall, prepend=previous)
        slots = np.rint(np.diff(due, prepend=previous_due) / period_ns)
        return {
            "period_s": period * 1e-9,
            "lateness_s": (wall - due) * 1e-9,
            "busy_s": h.busy_ns[rows] * 1e-9,
            "skipped_periods": (slots - 1).clip(min=0).astype(np.uint32),
        }

    def _grasp(self, rows: slice) -> dict[str, Any]:
        return {"separation_m": self.history.separation[rows], "width_m": self.width}

    # --- writing ------------------------------------------------------------------------------

    def write_rows(self, upto: int) -> None:
        """Encode and write ticks [done, upto) of the History, then flush the file."""
        if upto <= self.done:
            return
        if self.wall_clock:  # the timing of the ticks before: complete now (busy_ns comes last)
            self._keep_timing(self.done)
        for k0, rows in self.history.segments(self.done, upto):  # two where a ring wraps
            self._write_segment(k0, rows)
        self.done = upto
        self.writer.flush()

    def _write_segment(self, k0: int, rows: slice) -> None:
        """Ticks k0.. at the contiguous History rows `rows`."""
        n = rows.stop - rows.start
        self._tick0 = k0
        t_ns = self.history.t_ns[rows]
        stamps = _stamps("header.", t_ns)
        batches = []
        for cid, layout, columns in self.streams:
            data = layout.encode({**stamps, **columns(rows)}, n)
            batches.append((cid, layout.size, data))
        self.writer.write_ticks(batches, t_ns)
        first_tf = -(-k0 // self.tf_every) * self.tf_every  # the first tick with a /tf
        tf_rows = list(range(rows.start + first_tf - k0, rows.stop, self.tf_every))
        if tf_rows:
            self.writer.write_ticks(
                [(self.tf_channel, self.tf_layout.size, self._tf_batch(tf_rows))],
                self.history.t_ns[tf_rows],
            )

    def _keep_timing(self, upto: int) -> None:
        """Copy the loop timing of ticks [kept so far, upto) for the end-of-run statistics
        (a ring History overwrites them; wall-clock runs only: 16 bytes a tick)."""
        h = self.history
        for _, rows in h.segments(self._timing_kept, upto):
            self._wall.append(h.wall_ns[rows].copy())
            self._busy.append(h.busy_ns[rows].copy())
            self._due.append(h.t_ns[rows].copy())
        self._timing_kept = max(self._timing_kept, upto)

    def _tf_batch(self, ticks: list[int]) -> bytes:  # ticks: History rows
        if not ticks:
            return b""
        h = self.history
        cols: dict[str, Any] = {f: [] for f in self.tf_layout.fields if "transform." in f}
        offset = 0
        idx = np.asarray(ticks)
        for i, rtf in self.tfs:
            rtf.batch_columns(h.q[i][idx], offset, cols)
            offset += len(rtf.movable)
        obj = h.object[idx]
        base = f"transforms.{offset}.transform."
        for j, a in enumerate("xyz"):
            cols[f"{base}translation.{a}"] = obj[:, j]
        quat = h.object_quat[idx]
        for j, a in enumerate("xyzw"):
            cols[f"{base}rotation.{a}"] = quat[:, j]
        for i, quat_i in enumerate(self.sensor_quat):  # each fingertip's sensor frame
            base = f"transforms.{offset + 1 + i}.transform."
            x = h.x[idx, i]
            for j, a in enumerate("xyz"):
                cols[f"{base}translation.{a}"] = x[:, j]
            for j, a in enumerate("xyzw"):
                cols[f"{base}rotation.{a}"] = np.full(len(ticks), quat_i[j])
        t_ns = h.t_ns[idx]
        for e in range(offset + 1 + len(self.sensor_quat)):
            cols.update(_stamps(f"transforms.{e}.header.", t_ns))
        return self.tf_layout.encode(cols, len(ticks))

    def write_event(self, record: EventRecord) -> None:
        """Write one event to /events."""
        t_ns = int(round(record.t_s * 1e9))
        self.writer.write(
            EVENTS,
            {
                "header": {"stamp": _stamp(t_ns), "frame_id": "world"},
                "status": [
                    {
                        "level": record.level,
                        "name": record.name,
                        "message": record.values.get("message", record.name),
                        "hardware_id": "coopgrasp",
                        "values": [{"key": k, "value": v} for k, v in record.values.items()],
                    }
                ],
            },
            t_ns,
        )

    def finish(self) -> None:
        """Loop statistics (wall-clock runs), footer and summary: the file is finalised."""
        if self.wall_clock:
            from coopgrasp.core.timing import loop_timing

            self._keep_timing(self.done)
            wall = np.concatenate(self._wall) if self._wall else np.zeros(0, np.int64)
            busy = np.concatenate(self._busy) if self._busy else np.zeros(0, np.int64)
            due = np.concatenate(self._due) if self._due else np.zeros(0, np.int64)
            stats = loop_timing(wall, busy, self.rate_hz, due)
            if stats is not None:
                data = {k: f"{v:.6g}" for k, v in stats.as_dict().items()}
                self.writer.metadata("coopgrasp.loop_timing", data)
        self.writer.finish()

    def abandon(self) -> None:
        """Close the file as it is (after a write error): recoverable, not finalised."""
        self.writer.abandon()
