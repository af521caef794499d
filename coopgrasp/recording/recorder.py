"""Turns the run's sample buffers into log messages, off the control loop.

The loop only fills `History` rows and calls `flush(upto)` / `event(record)`, which queue work
for a writer thread: it encodes every row written since the previous flush in one vectorised
batch per topic, writes them in time order, closes the MCAP chunk and flushes the file, so a
crash loses at most one flush period. Errors of the writer (a full disk) surface at the next
call from the loop as `RecorderError`.
"""

from __future__ import annotations

import json
import platform
import queue
import subprocess
import threading
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp import __version__
from coopgrasp.core.history import History
from coopgrasp.core.records import EventRecord
from coopgrasp.recording.cdr import FixedLayout
from coopgrasp.recording.writer import LogWriter

CONTROLLER_STATE = "coopgrasp_msgs/ControllerState"
WRENCH = "geometry_msgs/WrenchStamped"
POSE = "geometry_msgs/PoseStamped"
GRASP = "coopgrasp_msgs/GraspState"
DIAGNOSTICS = "diagnostic_msgs/DiagnosticArray"
JOINT_STATE = "sensor_msgs/JointState"
TF = "tf2_msgs/TFMessage"
LOOP_TIMING = "coopgrasp_msgs/LoopTiming"
STRING = "std_msgs/String"
WORLD = {"header": {"frame_id": "world"}}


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


def prefixed_urdf(urdf_text: str, prefix: str) -> tuple[str, list[tuple[str, str, str, str]]]:
    """The URDF with every link and joint name prefixed `<prefix>/`, and its joints as
    (name, type, parent link, child link), unprefixed."""
    root = ET.fromstring(urdf_text)
    joints = []
    for j in root.iter("joint"):
        parent, child = j.find("parent"), j.find("child")
        joints.append((j.get("name"), j.get("type"), parent.get("link"), child.get("link")))
        j.set("name", f"{prefix}/{j.get('name')}")
        parent.set("link", f"{prefix}/{parent.get('link')}")
        child.set("link", f"{prefix}/{child.get('link')}")
    for link in root.iter("link"):
        link.set("name", f"{prefix}/{link.get('name')}")
    for mimic in root.iter("mimic"):
        mimic.set("joint", f"{prefix}/{mimic.get('joint')}")
    return ET.tostring(root, encoding="unicode"), joints


class _RobotTf:
    """Parent -> child transforms of one robot's URDF tree from Pinocchio FK."""

    def __init__(self, robot: RobotLog, urdf_text: str) -> None:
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
        out = [_transform("world", f"{name}/{self.root}", self.robot.base_position_m, base_q)]
        for (p, c), (t, q) in zip(
            self.fixed, self._relative(self.kin.home_q, self.fixed), strict=True
        ):
            out.append(_transform(f"{name}/{p}", f"{name}/{c}", t, q))
        return out

    def prototype(self) -> list[dict]:
        """The /tf entries of this robot (movable joints), for the fixed layout."""
        name = self.robot.name
        return [
            {"header": {"frame_id": f"{name}/{p}"}, "child_frame_id": f"{name}/{c}"}
            for p, c in self.movable
        ]

    def columns(self, q_act: np.ndarray, offset: int, cols: dict[str, list[float]]) -> None:
        """Append this tick's movable-joint transforms (from actuated q) to the column lists."""
        q, _ = self.kin.full_q(q_act)
        for j, (t, quat) in enumerate(self._relative(q, self.movable)):
            base = f"transforms.{offset + j}.transform."
            for a, v in zip("xyz", t, strict=True):
                cols[f"{base}translation.{a}"].append(v)
            for a, v in zip("xyzw", quat, strict=True):
                cols[f"{base}rotation.{a}"].append(v)


def _transform(parent: str, child: str, t: Any, q: Any) -> dict:
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": {"x": float(t[0]), "y": float(t[1]), "z": float(t[2])},
            "rotation": {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])},
        },
    }


class LogCore:
    """Writes one run's log (DESIGN.md section 4, docs/log-format.md) from a History.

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
    ) -> None:
        self.history = history
        self.rate_hz = rate_hz
        self.wall_clock = wall_clock
        self.writer = LogWriter(path, chunk_size=chunk_size, compression=compression)
        self.path = self.writer.path
        self.done = 0
        self.width = grasp_width_m
        self.tf_every = max(1, int(round(rate_hz / tf_rate_hz)))
        w = self.writer
        attachments = attachments or {}
        # (channel id, layout, columns(rows) -> dict) per per-tick topic, in write order
        self.streams: list[tuple[int, FixedLayout, Any]] = []
        state = FixedLayout(CONTROLLER_STATE, WORLD)
        self.tfs: list[tuple[int, _RobotTf]] = []
        for i, robot in enumerate(robots):
            name = robot.name
            self.streams.append(
                (w.channel(f"/{name}/controller_state", CONTROLLER_STATE), state, self._state(i))
            )
            sensor = {"header": {"frame_id": f"{name}/sensor"}}
            self.streams.append(
                (
                    w.channel(f"/{name}/force", WRENCH),
                    FixedLayout(WRENCH, sensor),
                    self._wrench(history.force, i),
                )
            )
            if simulated:
                self.streams.append(
                    (
                        w.channel(f"/{name}/force_true", WRENCH),
                        FixedLayout(WRENCH, sensor),
                        self._wrench(history.force_true, i),
                    )
                )
            names = [f"{name}/{j}" for j in robot.joint_names]
            if history.q[i].shape[1]:
                arrays = {
                    "position": history.q[i],
                    "velocity": history.dq[i],
                    "effort": history.tau[i],
                }
                self._joint_stream(f"/{name}/joint_states", names, arrays)
            if history.q_d[i].shape[1]:
                self._joint_stream(f"/{name}/joint_command", names, {"position": history.q_d[i]})
            nq = history.q[i].shape[1]
            urdf = attachments.get(f"{name}.urdf")
            if robot.spec is not None and urdf is not None and nq:
                self.tfs.append((i, _RobotTf(robot, urdf.decode())))
        self.streams.append((w.channel("/object/pose", POSE), FixedLayout(POSE, WORLD), self._pose))
        if grasp_width_m is not None:
            self.streams.append(
                (w.channel("/grasp", GRASP), FixedLayout(GRASP, WORLD), self._grasp)
            )
        if wall_clock:
            self.streams.append(
                (
                    w.channel("/loop/timing", LOOP_TIMING),
                    FixedLayout(LOOP_TIMING, WORLD),
                    self._timing,
                )
            )
        w.channel("/events", DIAGNOSTICS)
        tf_proto = [e for _, rtf in self.tfs for e in rtf.prototype()]
        tf_proto.append({"header": {"frame_id": "world"}, "child_frame_id": "object"})
        self.tf_layout = FixedLayout(TF, {"transforms": tf_proto})
        self.tf_channel = w.channel("/tf", TF)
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
                "rate_hz": f"{rate_hz:g}",
                "tf_rate_hz": f"{rate_hz / self.tf_every:g}",
                "python": platform.python_version(),
            },
        )
        w.attach("experiment.yaml", "application/yaml", resolved_yaml.encode())
        for name, data in attachments.items():
            w.attach(name, "application/xml", data)
        static = []
        for _, rtf in self.tfs:
            w.channel(f"/{rtf.robot.name}/robot_description", STRING)
            w.write(f"/{rtf.robot.name}/robot_description", {"data": rtf.description}, 0)
            static.extend(rtf.static())
        w.channel("/tf_static", TF)
        w.write("/tf_static", {"transforms": static}, 0)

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
        cols["pose.orientation.w"] = 1.0
        return cols

    def _timing(self, rows: slice) -> dict[str, Any]:
        h = self.history
        wall = h.wall_ns[rows].astype(np.float64)
        start = rows.start
        previous = h.wall_ns[start - 1] if start > 0 else wall[0] - 1e9 / self.rate_hz
        period = np.diff(wall, prepend=previous)
        deadline = np.arange(start, rows.stop) * (1e9 / self.rate_hz)
        return {
            "period_s": period * 1e-9,
            "lateness_s": (wall - deadline) * 1e-9,
            "busy_s": h.busy_ns[rows] * 1e-9,
        }

    def _grasp(self, rows: slice) -> dict[str, Any]:
        return {"separation_m": self.history.separation[rows], "width_m": self.width}

    # --- writing ------------------------------------------------------------------------------

    def write_rows(self, upto: int) -> None:
        """Encode and write rows [done, upto) of the History, then flush the file."""
        n = upto - self.done
        if n <= 0:
            return
        rows = slice(self.done, upto)
        t_ns = self.history.t_ns[rows]
        stamps = _stamps("header.", t_ns)
        batches = []
        for cid, layout, columns in self.streams:
            data = layout.encode({**stamps, **columns(rows)}, n)
            batches.append((cid, layout.size, data))
        self.writer.write_ticks(batches, t_ns)
        tf_rows = [k for k in range(self.done, upto) if k % self.tf_every == 0]
        if tf_rows:
            self.writer.write_ticks(
                [(self.tf_channel, self.tf_layout.size, self._tf_batch(tf_rows))],
                self.history.t_ns[tf_rows],
            )
        self.done = upto
        self.writer.flush()

    def _tf_batch(self, ticks: list[int]) -> bytes:
        if not ticks:
            return b""
        h = self.history
        cols: dict[str, list[float]] = {f: [] for f in self.tf_layout.fields if "transform." in f}
        offset = 0
        for i, rtf in self.tfs:
            for k in ticks:
                rtf.columns(h.q[i][k], offset, cols)
            offset += len(rtf.movable)
        idx = np.asarray(ticks)
        obj = h.object[idx]
        base = f"transforms.{offset}.transform."
        for j, a in enumerate("xyz"):
            cols[f"{base}translation.{a}"] = obj[:, j]
        cols[f"{base}rotation.w"] = np.ones(len(ticks))
        for a in "xyz":
            cols[f"{base}rotation.{a}"] = np.zeros(len(ticks))
        t_ns = h.t_ns[idx]
        for e in range(offset + 1):
            cols.update(_stamps(f"transforms.{e}.header.", t_ns))
        return self.tf_layout.encode(cols, len(ticks))

    def write_event(self, record: EventRecord) -> None:
        """Write one event to /events."""
        t_ns = int(round(record.t_s * 1e9))
        self.writer.write(
            "/events",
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

            h = self.history
            stats = loop_timing(h.wall_ns[: self.done], h.busy_ns[: self.done], self.rate_hz)
            if stats is not None:
                data = {k: f"{v:.6g}" for k, v in stats.as_dict().items()}
                self.writer.metadata("coopgrasp.loop_timing", data)
        self.writer.finish()

    def abandon(self) -> None:
        """Close the file as it is (after a write error): recoverable, not finalised."""
        self.writer.abandon()


class Recorder:
    """The log written by a thread of this process: the loop calls flush, event and close."""

    def __init__(self, path: Path, history: History, **options: Any) -> None:
        self.core = LogCore(path, history, **options)
        self.path = self.core.path
        # bounded: a simulation faster than the disk waits for the writer instead of queueing
        # an ever longer backlog (and a long wait at the end)
        self._jobs: queue.Queue = queue.Queue(maxsize=64)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="coopgrasp-recorder", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while True:
            job, arg = self._jobs.get()
            try:
                if self._error is None:
                    if job == "flush":
                        self.core.write_rows(arg)
                    elif job == "event":
                        self.core.write_event(arg)
                if job == "stop":
                    return
            except BaseException as exc:  # kept and re-raised in the loop's thread
                self._error = exc
            finally:
                self._jobs.task_done()

    def _check(self) -> None:
        if self._error is not None:
            err = self._error
            raise RecorderError(f"cannot write the log {self.path}: {err}") from err

    # --- called from the control loop --------------------------------------------------------

    def flush(self, upto: int) -> None:
        """Queue rows [done, upto) for encoding and writing."""
        self._check()
        self._jobs.put(("flush", upto))

    def event(self, record: EventRecord) -> None:
        """Queue one event for /events."""
        self._check()
        self._jobs.put(("event", record))

    def close(self, upto: int) -> None:
        """Write what is left, finalise the file and stop the writer thread."""
        self._jobs.put(("flush", upto))
        self._jobs.put(("stop", None))
        self._thread.join()
        try:
            if self._error is None:
                self.core.finish()
            else:
                self.core.abandon()
        finally:
            self._check()
