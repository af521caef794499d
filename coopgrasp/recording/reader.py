"""Read a coopgrasp log back into arrays (the same names as the run's `History`).

The fixed-layout per-tick topics are decoded in one vectorised pass each (numpy views of the
CDR bytes, the layouts of `recording/cdr.py`); events go through mcap-ros2-support's decoder.
An unfinalized log (a crash, a kill) is read linearly up to its last complete record, with a
warning.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from coopgrasp.pipeline.events import EventRecord
from coopgrasp.recording.cdr import FixedLayout
from coopgrasp.recording.recorder import CONTROLLER_STATE, GRASP, POSE, WORLD


class UnfinalizedLogWarning(UserWarning):
    """The log has no summary section: it was cut short; read linearly."""


@dataclass
class LogData:
    """A log as arrays: one row per tick, robot columns in the order of `robot_names`."""

    path: Path
    robot_names: list[str]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    t_ns: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    x_c: np.ndarray
    x_r: np.ndarray
    force: np.ndarray
    force_true: np.ndarray
    force_ref: np.ndarray
    error: np.ndarray
    object: np.ndarray
    separation: np.ndarray | None
    width_m: float | None
    events: list[EventRecord] = field(default_factory=list)
    finalized: bool = True

    @property
    def count(self) -> int:
        """Number of ticks."""
        return int(self.t_ns.size)

    @property
    def t_s(self) -> np.ndarray:
        """Tick times in seconds."""
        return self.t_ns * 1e-9

    @property
    def experiment(self) -> dict[str, Any]:
        """The resolved experiment (from the attachment)."""
        import yaml

        return yaml.safe_load(self.attachments.get("experiment.yaml", b"{}"))


def _iter_records(f) -> tuple[Any, bool]:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    try:
        summary = reader.get_summary()
    except Exception:  # a truncated file has no readable summary
        summary = None
    if summary is not None:
        return reader, True
    f.seek(0)
    from mcap.reader import NonSeekingReader

    return NonSeekingReader(f, decoder_factories=[DecoderFactory()]), False


def read_log(path: str | Path) -> LogData:
    """Read a coopgrasp MCAP log into arrays."""
    path = Path(path)
    raw: dict[str, list[bytes]] = {}
    events: list[EventRecord] = []
    metadata: dict[str, dict[str, str]] = {}
    attachments: dict[str, bytes] = {}
    with open(path, "rb") as f:
        reader, finalized = _iter_records(f)
        if not finalized:
            warnings.warn(
                f"{path} is unfinalized (no summary): read linearly up to its last complete "
                "record; `coopgrasp log recover` writes a finalized copy",
                UnfinalizedLogWarning,
                stacklevel=2,
            )
        decoders = DecoderFactory()
        decode_event = None
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if channel.topic != "/events":
                    raw.setdefault(channel.topic, []).append(message.data)
                    continue
                if decode_event is None:
                    decode_event = decoders.decoder_for(channel.message_encoding, schema)
                decoded = decode_event(message.data)
                t = decoded.header.stamp.sec + decoded.header.stamp.nanosec * 1e-9
                for st in decoded.status:
                    values = {kv.key: kv.value for kv in st.values}
                    events.append(EventRecord(t, st.name, int(st.level), values))
            f.seek(0)
            metadata = {m.name: dict(m.metadata) for m in _iter_records(f)[0].iter_metadata()}
            f.seek(0)
            attachments = {a.name: bytes(a.data) for a in _iter_records(f)[0].iter_attachments()}
        except Exception as exc:  # the tail of a cut-short file
            if finalized:
                raise
            warnings.warn(
                f"{path}: stopped at a damaged record ({exc})", UnfinalizedLogWarning, stacklevel=2
            )
    names = json.loads(metadata.get("coopgrasp", {}).get("robots", "[]"))
    if not names:
        names = [t.split("/")[1] for t in raw if t.endswith("/controller_state")]
    return _assemble(path, names, raw, events, metadata, attachments, finalized)


def _decode(layout: FixedLayout, chunks: list[bytes]) -> np.ndarray:
    return np.frombuffer(b"".join(chunks), dtype=layout.dtype)


def _assemble(path, names, raw, events, metadata, attachments, finalized) -> LogData:
    state = FixedLayout(CONTROLLER_STATE, WORLD)
    cols = [_decode(state, raw.get(f"/{n}/controller_state", [])) for n in names]
    n = min((c.size for c in cols), default=0)
    cols = [c[:n] for c in cols]

    def stack(field: str) -> np.ndarray:
        return np.stack([c[field] for c in cols], axis=1) if cols else np.zeros((n, 0))

    def point(field: str) -> np.ndarray:
        return np.stack([stack(f"{field}.{a}") for a in "xyz"], axis=2)

    t_ns = (
        (
            cols[0]["header.stamp.sec"].astype(np.int64) * 1_000_000_000
            + cols[0]["header.stamp.nanosec"]
        )
        if cols
        else np.zeros(0, np.int64)
    )
    pose = _decode(FixedLayout(POSE, WORLD), raw.get("/object/pose", []))[:n]
    obj = (
        np.stack([pose[f"pose.position.{a}"] for a in "xyz"], axis=1)
        if pose.size
        else np.zeros((n, 3))
    )
    grasp_raw = raw.get("/grasp")
    separation = width = None
    if grasp_raw:
        g = _decode(FixedLayout(GRASP, WORLD), grasp_raw)[:n]
        separation = np.array(g["separation_m"])
        width = float(g["width_m"][0]) if g.size else None
    return LogData(
        path=path,
        robot_names=list(names),
        metadata=metadata,
        attachments=attachments,
        t_ns=np.asarray(t_ns, np.int64),
        x=point("actual"),
        x_d=point("desired"),
        x_c=point("commanded"),
        x_r=stack("offset_m"),
        force=stack("force_n"),
        force_true=stack("force_true_n"),
        force_ref=stack("force_ref_n"),
        error=stack("force_error_n"),
        object=obj,
        separation=separation,
        width_m=width,
        events=events,
        finalized=finalized,
    )
