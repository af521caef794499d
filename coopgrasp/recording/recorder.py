"""Turns the run's sample buffers into log messages, one batch per flush period.

The control loop only fills `History` rows; `flush(upto)` encodes every row written since the
previous flush and hands the messages to the MCAP writer.
"""

from __future__ import annotations

import json
import platform
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp import __version__
from coopgrasp.pipeline.events import EventRecord
from coopgrasp.pipeline.history import History
from coopgrasp.recording.cdr import FixedLayout
from coopgrasp.recording.writer import LogWriter

CONTROLLER_STATE = "coopgrasp_msgs/ControllerState"
WRENCH = "geometry_msgs/WrenchStamped"
POSE = "geometry_msgs/PoseStamped"
GRASP = "coopgrasp_msgs/GraspState"
DIAGNOSTICS = "diagnostic_msgs/DiagnosticArray"


def _stamp(t_ns: int) -> dict:
    return {"sec": int(t_ns // 1_000_000_000), "nanosec": int(t_ns % 1_000_000_000)}


class Recorder:
    """Writes one run's log: topics per robot, the object, the grasp, events, metadata."""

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
        attachments: dict[str, bytes] | None = None,
    ) -> None:
        self.history = history
        self.writer = LogWriter(path, chunk_size=chunk_size, compression=compression)
        self.path = self.writer.path
        self.done = 0
        self.width = grasp_width_m
        w = self.writer
        world = {"header.frame_id": "world"}
        # (channel id, layout, columns(rows) -> dict) per per-tick topic, in write order
        self.streams: list[tuple[int, FixedLayout, Any]] = []
        state = FixedLayout(CONTROLLER_STATE, world)
        for i, name in enumerate(history.robot_names):
            cid = w.channel(f"/{name}/controller_state", CONTROLLER_STATE)
            self.streams.append((cid, state, partial(self._state_columns, i)))
            wrench = FixedLayout(WRENCH, {"header.frame_id": f"{name}/sensor"})
            cid = w.channel(f"/{name}/force", WRENCH)
            self.streams.append((cid, wrench, partial(self._force_columns, i)))
        cid = w.channel("/object/pose", POSE)
        self.streams.append((cid, FixedLayout(POSE, world), self._pose_columns))
        if grasp_width_m is not None:
            cid = w.channel("/grasp", GRASP)
            self.streams.append((cid, FixedLayout(GRASP, world), self._grasp_columns))
        w.channel("/events", DIAGNOSTICS)
        w.metadata(
            "coopgrasp",
            {
                "version": __version__,
                "experiment": experiment_name,
                "seed": str(seed),
                "backend": backend,
                "start_time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "robots": json.dumps(history.robot_names),
                "python": platform.python_version(),
            },
        )
        w.attach("experiment.yaml", "application/yaml", resolved_yaml.encode())
        for name, data in (attachments or {}).items():
            w.attach(name, "application/xml", data)

    @staticmethod
    def _stamp_columns(t_ns: np.ndarray) -> dict[str, np.ndarray]:
        return {
            "header.stamp.sec": t_ns // 1_000_000_000,
            "header.stamp.nanosec": t_ns % 1_000_000_000,
        }

    def _state_columns(self, i: int, rows: slice) -> dict[str, Any]:
        h = self.history
        cols: dict[str, Any] = {
            "force_ref_n": h.force_ref[rows, i],
            "force_n": h.force[rows, i],
            "force_true_n": h.force_true[rows, i],
            "force_error_n": h.error[rows, i],
            "offset_m": h.x_r[rows, i],
        }
        for field_name, arr in (("desired", h.x_d), ("commanded", h.x_c), ("actual", h.x)):
            for j, axis in enumerate("xyz"):
                cols[f"{field_name}.{axis}"] = arr[rows, i, j]
        return cols

    def _force_columns(self, i: int, rows: slice) -> dict[str, Any]:
        return {"wrench.force.z": self.history.force[rows, i]}

    def _pose_columns(self, rows: slice) -> dict[str, Any]:
        obj = self.history.object[rows]
        cols: dict[str, Any] = {f"pose.position.{a}": obj[:, j] for j, a in enumerate("xyz")}
        cols["pose.orientation.w"] = 1.0
        return cols

    def _grasp_columns(self, rows: slice) -> dict[str, Any]:
        return {"separation_m": self.history.separation[rows], "width_m": self.width}

    def flush(self, upto: int) -> None:
        """Encode rows [done, upto) of the history in batches, write them in time order, flush."""
        n = upto - self.done
        if n <= 0:
            return
        rows = slice(self.done, upto)
        t_ns = self.history.t_ns[rows]
        stamps = self._stamp_columns(t_ns)
        batches = []
        for cid, layout, columns in self.streams:
            data = layout.encode({**stamps, **columns(rows)}, n)
            batches.append((cid, layout.size, data))
        write = self.writer.write_cdr
        for k, t in enumerate(t_ns.tolist()):
            for cid, size, data in batches:
                write(cid, data[k * size : (k + 1) * size], t)
        self.done = upto
        self.writer.flush()

    def event(self, record: EventRecord) -> None:
        """Write one event to /events immediately."""
        t_ns = int(round(record.t_s * 1e9))
        self.writer.write(
            "/events",
            {
                "header": {"stamp": _stamp(t_ns), "frame_id": "world"},
                "status": [
                    {
                        "level": record.level,
                        "name": record.name,
                        "message": record.name,
                        "hardware_id": "coopgrasp",
                        "values": [{"key": k, "value": v} for k, v in record.values.items()],
                    }
                ],
            },
            t_ns,
        )

    def close(self, upto: int) -> None:
        """Write what is left and finalise the file."""
        try:
            self.flush(upto)
        finally:
            self.writer.finish()
