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

from coopgrasp.core.records import EventRecord
from coopgrasp.recording.cdr import FixedLayout
from coopgrasp.recording.fastread import Messages, decoder_for, read_messages
from coopgrasp.recording.topics import (
    CONTACT_LEAF,
    CONTROLLER_STATE,
    EVENTS,
    GRASP,
    GRASP_TOPIC,
    OBJECT_POSE,
    POSE,
    WORLD,
    WRENCH,
    robot_of,
    robot_topic,
)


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
    # the object's orientation, unit quaternion (x, y, z, w), world frame, one row per tick
    object_quat: np.ndarray | None = None
    # per robot, the true tool contact's normal and friction force (N); None if not logged
    contact_normal: np.ndarray | None = None
    contact_tangential: np.ndarray | None = None

    @property
    def cone_ratio(self) -> np.ndarray | None:
        """|f_t| / f_n of each robot's true contact (NaN without contact); None if not logged."""
        if self.contact_normal is None or self.contact_tangential is None:
            return None
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = self.contact_tangential / self.contact_normal
        ratio[~(self.contact_normal > 0)] = np.nan
        return ratio

    @property
    def count(self) -> int:
        """Number of ticks."""
        return int(self.t_ns.size)

    @property
    def t_s(self) -> np.ndarray:
        """Tick times in seconds (divided, not multiplied: the nearest double to each stamp)."""
        return self.t_ns / 1e9

    @property
    def experiment(self) -> dict[str, Any]:
        """The resolved experiment (from the attachment)."""
        import yaml

        # libyaml's parser when PyYAML has it (the same safe loader, ~10x faster)
        loader = yaml.CSafeLoader if yaml.__with_libyaml__ else yaml.SafeLoader
        return yaml.load(self.attachments.get("experiment.yaml", b"{}"), Loader=loader)


def read_log(path: str | Path) -> LogData:
    """Read a coopgrasp MCAP log into arrays (warns and reads what is there if cut short)."""
    path = Path(path)
    return log_data(path, read_messages(path))


def log_data(path: Path, msgs: Messages) -> LogData:
    """The arrays of a log already read with `read_messages` (warns if it was cut short)."""
    if not msgs.complete:
        warnings.warn(
            f"{path} is unfinalized or damaged ({msgs.stopped}): read every intact chunk; "
            "`coopgrasp log recover` writes a finalized copy",
            UnfinalizedLogWarning,
            stacklevel=3,
        )
    events: list[EventRecord] = []
    if msgs.count(EVENTS):
        decode = decoder_for(msgs, EVENTS)
        for raw in msgs.payloads(EVENTS):
            decoded = decode(raw)
            t = (decoded.header.stamp.sec * 1_000_000_000 + decoded.header.stamp.nanosec) / 1e9
            for st in decoded.status:
                values = {kv.key: kv.value for kv in st.values}
                events.append(EventRecord(t, st.name, int(st.level), values))
    names = json.loads(msgs.metadata.get("coopgrasp", {}).get("robots", "[]"))
    if not names:
        names = [
            robot_of(t) for t in msgs.topics if t == robot_topic(robot_of(t), "controller_state")
        ]
    return _assemble(path, names, msgs, events)


def _decode(layout: FixedLayout, msgs: Messages, topic: str) -> np.ndarray:
    """The messages of one fixed-layout topic; a message of another size (not written by
    this layout) is left out rather than shifting every one after it."""
    return msgs.fixed(topic, layout.dtype.itemsize).view(layout.dtype).reshape(-1)


def _stamps(rows: np.ndarray) -> np.ndarray:
    return rows["header.stamp.sec"].astype(np.int64) * 1_000_000_000 + rows[
        "header.stamp.nanosec"
    ].astype(np.int64)


def _unique(stamps: np.ndarray) -> np.ndarray:
    """Sorted unique stamps (an intact log's are already: then no sort)."""
    if stamps.size < 2 or bool((stamps[1:] > stamps[:-1]).all()):
        return stamps
    return np.unique(stamps)


def _intersect(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The stamps in both sorted unique arrays (an intact log's topics share them all)."""
    if a.shape == b.shape and bool((a == b).all()):
        return a
    return np.intersect1d(a, b)


def _on(rows: np.ndarray, ticks: np.ndarray) -> np.ndarray:
    """The rows of a per-tick topic at the given tick stamps (first row of each stamp)."""
    stamps = _stamps(rows)
    if stamps.shape == ticks.shape and bool((stamps == ticks).all()):
        return rows  # one row per tick, every tick: an intact log
    _, first = np.unique(stamps, return_index=True)
    rows, stamps = rows[first], stamps[first]
    return rows[np.isin(stamps, ticks)]


def _object(pose: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray | None]:
    """The object's centre (n, 3) and orientation quaternion x, y, z, w (None: not logged)."""
    if not pose.size:
        return np.zeros((n, 3)), None
    obj = np.stack([pose[f"pose.position.{a}"] for a in "xyz"], axis=1)
    return obj, np.stack([pose[f"pose.orientation.{a}"] for a in "xyzw"], axis=1)


def _contacts(msgs: Messages, names, ticks) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Each robot's true contact, normal and friction force (N), at the kept ticks, if the
    log has them (a damaged log missing some of them: not read)."""
    topics = [robot_topic(name, CONTACT_LEAF) for name in names]
    if not names or not all(msgs.count(tp) for tp in topics):
        return None, None
    decoded = [
        _on(
            _decode(FixedLayout(WRENCH, {"header": {"frame_id": f"{name}/contact"}}), msgs, tp),
            ticks,
        )
        for name, tp in zip(names, topics, strict=True)
    ]
    if any(d.size != ticks.size for d in decoded):
        return None, None
    normal = np.stack([d["wrench.force.z"] for d in decoded], axis=1)
    return normal, np.stack([d["wrench.force.x"] for d in decoded], axis=1)


def _assemble(path: Path, names: list[str], msgs: Messages, events: list[EventRecord]) -> LogData:
    state = FixedLayout(CONTROLLER_STATE, WORLD)
    cols = [_decode(state, msgs, robot_topic(n, "controller_state")) for n in names]
    # a damaged log may lack a span of one topic and not another: keep the ticks every robot's
    # state has (and the object pose, if logged), each once, in time order
    ticks = _unique(_stamps(cols[0])) if cols else np.zeros(0, np.int64)
    for c in cols[1:]:
        ticks = _intersect(ticks, _unique(_stamps(c)))
    pose = _decode(FixedLayout(POSE, WORLD), msgs, OBJECT_POSE)
    if pose.size:
        ticks = _intersect(ticks, _unique(_stamps(pose)))
    cols = [_on(c, ticks) for c in cols]
    n = ticks.size

    def stack(field: str) -> np.ndarray:
        return np.stack([c[field] for c in cols], axis=1) if cols else np.zeros((n, 0))

    def point(field: str) -> np.ndarray:
        return np.stack([stack(f"{field}.{a}") for a in "xyz"], axis=2)

    t_ns = ticks.astype(np.int64)
    pose = _on(pose, ticks) if pose.size else pose
    obj, quat = _object(pose, n)
    normal, tangential = _contacts(msgs, names, ticks)
    separation = width = None
    if msgs.count(GRASP_TOPIC):
        g = _decode(FixedLayout(GRASP, WORLD), msgs, GRASP_TOPIC)
        width = float(g["width_m"][0]) if g.size else None
        g = _on(g, ticks)
        if g.size == n:
            separation = np.array(g["separation_m"])
        else:  # a span of /grasp lost: the separation at the kept ticks, NaN where missing
            separation = np.full(n, np.nan)
            separation[np.isin(ticks, _stamps(g))] = g["separation_m"]
    return LogData(
        path=path,
        robot_names=list(names),
        metadata=msgs.metadata,
        attachments=msgs.attachments,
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
        finalized=msgs.complete,
        object_quat=quat,
        contact_normal=normal,
        contact_tangential=tangential,
    )
