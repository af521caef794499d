"""`coopgrasp replay`: a log in the Rerun viewer (or an .rrd file), built with columnar sends.

- 3-D: each robot's URDF (the logged attachment) as an entity tree world/<robot>/<link>/...,
  one entity per link whose transform is the logged /tf_static or /tf parent->child transform,
  so Rerun composes the chain; link geometry (boxes, spheres, cylinders, meshes) from the URDF;
  the object as a box following /object/pose; the force as an arrow at each fingertip.
- Plots (N and mm): forces against F_r, X_d / X_c / X along the grasp axis, X_r, H against W,
  and the events as a text log and as markers. One `send_columns` call per signal.

Where the stream goes (a viewer, the web, a file, a picture) is `replay/viewer.py`'s business.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp.recording.cdr import FixedLayout
from coopgrasp.recording.fastread import Messages, decoder_for, read_messages
from coopgrasp.recording.reader import LogData, log_data
from coopgrasp.recording.topics import TF, TF_STATIC, TF_TOPIC

COLORS = [(70, 130, 230), (230, 120, 50), (60, 170, 90), (180, 80, 180)]
GREY = (170, 170, 170)


@dataclass
class TfColumns:
    """A log's transforms: the static ones, and /tf as columns (one row per /tf message)."""

    static: list[dict]  # {"parent", "child", "t": (x, y, z) m, "q": (x, y, z, w)}
    parents: list[str]  # /tf parent frame of each transform of a message
    children: list[str]
    t_ns: np.ndarray  # /tf stamps, ns since the start of the run
    rows: np.ndarray | None  # the /tf messages decoded (FixedLayout fields), None without /tf


@dataclass
class ReplayLog(LogData):
    """A log read for the replay: its arrays and its transforms, from one read of the file."""

    tf: TfColumns | None = None


def _tf_columns(msgs: Messages) -> TfColumns:
    """The static transforms and the /tf columns of a log already read."""
    static: list[dict] = []
    if msgs.count(TF_STATIC):
        decode = decoder_for(msgs, TF_STATIC)
        for raw in msgs.payloads(TF_STATIC):
            for tr in decode(raw).transforms:
                t, q = tr.transform.translation, tr.transform.rotation
                static.append(
                    {
                        "parent": tr.header.frame_id,
                        "child": tr.child_frame_id,
                        "t": (t.x, t.y, t.z),
                        "q": (q.x, q.y, q.z, q.w),
                    }
                )
    if not msgs.count(TF_TOPIC):
        return TfColumns(static, [], [], np.zeros(0, np.int64), None)
    first = decoder_for(msgs, TF_TOPIC)(msgs.payloads(TF_TOPIC, limit=1)[0])
    parents = [tr.header.frame_id for tr in first.transforms]
    children = [tr.child_frame_id for tr in first.transforms]
    proto = {
        "transforms": [
            {"header": {"frame_id": p}, "child_frame_id": c}
            for p, c in zip(parents, children, strict=True)
        ]
    }
    layout = FixedLayout(TF, proto)
    rows = msgs.fixed(TF_TOPIC, layout.size).view(layout.dtype).reshape(-1)
    t_ns = (
        rows["transforms.0.header.stamp.sec"].astype(np.int64) * 1_000_000_000
        + rows["transforms.0.header.stamp.nanosec"]
    )
    return TfColumns(static, parents, children, t_ns, rows)


def _entity_paths(edges: list[tuple[str, str]]) -> dict[str, str]:
    """Frame -> entity path, following parent links from 'world'."""
    parent_of = {c: p for p, c in edges}
    paths: dict[str, str] = {"world": "world"}

    def path(frame: str) -> str:
        if frame not in paths:
            parent = parent_of.get(frame, "world")
            paths[frame] = f"{path(parent)}/{frame.replace('/', '_')}"
        return paths[frame]

    for _, c in edges:
        path(c)
    return paths


def _origin(el: ET.Element | None) -> tuple[list[float], list[float]]:
    """A URDF <origin> as (translation, quaternion xyzw)."""
    if el is None:
        return [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]
    xyz = [float(v) for v in el.get("xyz", "0 0 0").split()]
    r, p, y = (float(v) for v in el.get("rpy", "0 0 0").split())
    cr, sr, cp, sp, cy, sy = (
        math.cos(r / 2),
        math.sin(r / 2),
        math.cos(p / 2),
        math.sin(p / 2),
        math.cos(y / 2),
        math.sin(y / 2),
    )
    quat = [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
    return xyz, quat


def mesh_asset(filename: str, attachments: dict[str, bytes]) -> tuple[bytes, str] | None:
    """A visual mesh's bytes and media type: from the log's attachments (meshes travel with
    the log), else from the file if it is here and Rerun reads it; None if neither."""
    from coopgrasp.robots.meshes import RERUN_FORMATS

    name = attachments.get(f"meshes/index/{filename}")
    if name is not None and name.decode() in attachments:
        key = name.decode()
        return attachments[key], RERUN_FORMATS[Path(key).suffix]
    path = Path(filename)
    if path.is_file() and path.suffix.lower() in RERUN_FORMATS:
        return path.read_bytes(), RERUN_FORMATS[path.suffix.lower()]
    return None


def _log_geometry(
    rr: Any,
    rec: Any,
    urdf: str,
    robot: str,
    paths: dict[str, str],
    color: tuple,
    attachments: dict[str, bytes],
) -> None:
    for link in ET.fromstring(urdf).iter("link"):
        frame = f"{robot}/{link.get('name')}"
        if frame not in paths:
            continue
        for k, visual in enumerate(link.findall("visual")):
            geom = visual.find("geometry")
            if geom is None or len(geom) == 0:
                continue
            shape = geom[0]
            entity = f"{paths[frame]}/visual_{k}"
            t, q = _origin(visual.find("origin"))
            rec.log(entity, rr.Transform3D(translation=t, quaternion=q), static=True)
            if shape.tag == "box":
                size = [float(v) / 2 for v in shape.get("size").split()]
                rec.log(
                    entity,
                    rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid"),
                    static=True,
                )
            elif shape.tag == "sphere":
                r = float(shape.get("radius"))
                rec.log(
                    entity,
                    rr.Ellipsoids3D(
                        half_sizes=[[r, r, r]], colors=[(240, 140, 70)], fill_mode="solid"
                    ),
                    static=True,
                )
            elif shape.tag == "cylinder":
                rec.log(
                    entity,
                    rr.Cylinders3D(
                        lengths=[float(shape.get("length"))],
                        radii=[float(shape.get("radius"))],
                        colors=[color],
                    ),
                    static=True,
                )
            elif shape.tag == "mesh":
                asset = mesh_asset(shape.get("filename", ""), attachments)
                if asset is not None:
                    rec.log(entity, rr.Asset3D(contents=asset[0], media_type=asset[1]), static=True)


def _blueprint(names: list[str]) -> Any:
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="robots and object"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/force", name="forces vs F_r (N)"),
                rrb.TimeSeriesView(
                    origin="plots/position", name="X_d, X_c, X on the grasp axis (mm)"
                ),
                rrb.TimeSeriesView(origin="plots/offset", name="X_r (mm)"),
                rrb.TimeSeriesView(origin="plots/separation", name="H vs W (mm)"),
                rrb.TextLogView(origin="events", name="events"),
            ),
            column_shares=[2, 3],
        ),
        collapse_panels=True,
    )


def read_replay(log: Path) -> ReplayLog:
    """A log as arrays and transform columns, the file read once."""
    msgs = read_messages(log)
    data = log_data(log, msgs)
    return ReplayLog(**vars(data), tf=_tf_columns(msgs))


def open_stream(log: Path) -> tuple[Any, LogData]:
    """A recording stream for `log` (no sink yet) and the log read back as arrays."""
    import rerun as rr

    data = read_replay(log)
    rec = rr.RecordingStream(
        "coopgrasp",
        recording_id=f"{data.metadata.get('coopgrasp', {}).get('experiment', 'run')}-{log.stem}",
    )
    return rec, data


def empty_layout(log: Path, save: Path) -> None:
    """An .rrd holding only the replay's layout (blueprint) for `log`, no data: what the viewer
    shows before anything has loaded (the reference picture of the screenshot test)."""
    rec, data = open_stream(log)
    rec.save(str(save))
    rec.send_blueprint(_blueprint(data.robot_names))
    rec.flush()
    rec.disconnect()


def send(rec: Any, data: LogData, log: Path) -> None:
    """Send a log's contents into a recording stream that already has its sink."""
    import rerun as rr

    exp = data.experiment
    rec.send_blueprint(_blueprint(data.robot_names))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    times = rr.TimeColumn("time", duration=data.t_ns * 1e-9)

    # 3-D: the robot trees from the transforms, geometry from the logged URDFs
    tf = data.tf if isinstance(data, ReplayLog) else None
    if tf is None:  # a LogData read elsewhere: read its transforms now
        tf = _tf_columns(read_messages(log, {TF_TOPIC, TF_STATIC}))
    static, parents, children, tf_rows = tf.static, tf.parents, tf.children, tf.rows
    edges = [(s["parent"], s["child"]) for s in static] + list(zip(parents, children, strict=True))
    paths = _entity_paths(edges)
    for s in static:
        rec.log(
            paths[s["child"]], rr.Transform3D(translation=s["t"], quaternion=s["q"]), static=True
        )
    tf_times = rr.TimeColumn("time", duration=tf.t_ns * 1e-9)
    for j, child in enumerate(children):
        if child == "object":
            continue
        base = f"transforms.{j}.transform."
        trans = np.stack([tf_rows[f"{base}translation.{a}"] for a in "xyz"], axis=1)
        quat = np.stack([tf_rows[f"{base}rotation.{a}"] for a in "xyzw"], axis=1)
        rec.send_columns(
            paths[child],
            indexes=[tf_times],
            columns=rr.Transform3D.columns(translation=trans, quaternion=quat),
        )
    for i, name in enumerate(data.robot_names):
        urdf = data.attachments.get(f"{name}.urdf")
        if urdf is not None:
            color = COLORS[i % len(COLORS)]
            _log_geometry(rr, rec, urdf.decode(), name, paths, color, data.attachments)
    shape = exp.get("object", {}).get("shape", {})
    if shape.get("type") == "cylinder":  # upright: rerun's cylinders run along their z too
        body = rr.Cylinders3D(
            lengths=[shape["height_m"]],
            radii=[shape["radius_m"]],
            colors=[(235, 235, 220)],
            fill_mode="solid",
        )
    else:
        size = shape.get("size_m", [0.05, 0.06, 0.06])
        body = rr.Boxes3D(
            half_sizes=[[s / 2 for s in size]], colors=[(235, 235, 220)], fill_mode="solid"
        )
    rec.log("world/object", body, static=True)
    pose = {"translation": data.object}
    if data.object_quat is not None:  # the block's tilt (/object/pose carries it)
        pose["quaternion"] = data.object_quat
    rec.send_columns("world/object", indexes=[times], columns=rr.Transform3D.columns(**pose))

    # force arrows at the fingertips, pointing along the approach (1 N = 2 cm)
    for i, name in enumerate(data.robot_names):
        approach = np.asarray(
            exp.get("robots", {}).get(name, {}).get("approach_axis", [1, 0, 0]), float
        )
        vectors = data.force[:, i : i + 1] * approach[None, :] * 0.02
        rec.send_columns(
            f"world/forces/{name}",
            indexes=[times],
            columns=rr.Arrows3D.columns(
                origins=data.x[:, i] - vectors,
                vectors=vectors,
                colors=np.tile(COLORS[i % len(COLORS)], (data.count, 1)),
            ),
        )

    # plots, in display units (mm); each robot in its 3-D colour, references in grey
    plots = plot_series(data.robot_names, bool(np.isfinite(data.force_true).all()), data)
    log_series_styles(rec, plots)
    for entity, _, _, _, values in plots:
        column = values(data)
        rec.send_columns(entity, indexes=[times], columns=rr.Scalars.columns(scalars=column))
    if data.events:
        ev_force = [float(np.interp(e.t_s, data.t_s, data.force[:, 0])) for e in data.events]
        send_events(rec, data.events, ev_force)
    rec.flush()


Series = tuple[str, str, tuple, float, Callable[[Any], np.ndarray]]


def plot_series(names: list[str], with_true: bool, data: Any) -> list[Series]:
    """The replay's (and the live view's) plotted signals: (entity, label, colour, width,
    values(rows) in display units), `rows` holding History/LogData-named arrays."""
    out: list[Series] = []
    for i, name in enumerate(names):
        c = COLORS[i % len(COLORS)]
        light = tuple(int(v + (255 - v) * 0.5) for v in c)
        out.append(
            (f"plots/force/{name}/measured", f"F {name} (N)", c, 1.5, lambda d, i=i: d.force[:, i])
        )
        if with_true:
            out.append(
                (
                    f"plots/force/{name}/true",
                    f"F true {name}",
                    light,
                    0.5,
                    lambda d, i=i: d.force_true[:, i],
                )
            )
        out += [
            (
                f"plots/force/{name}/reference",
                f"F_r {name}",
                GREY,
                1.0,
                lambda d, i=i: d.force_ref[:, i],
            ),
            (
                f"plots/position/{name}/X_d",
                f"X_d {name} (mm)",
                GREY,
                1.0,
                lambda d, i=i: d.x_d[:, i, 0] * 1e3,
            ),
            (
                f"plots/position/{name}/X_c",
                f"X_c {name}",
                light,
                2.5,
                lambda d, i=i: d.x_c[:, i, 0] * 1e3,
            ),
            (f"plots/position/{name}/X", f"X {name}", c, 1.0, lambda d, i=i: d.x[:, i, 0] * 1e3),
            (f"plots/offset/{name}", f"X_r {name} (mm)", c, 1.5, lambda d, i=i: d.x_r[:, i] * 1e3),
        ]
    separation = data.separation
    if separation is not None and np.isfinite(separation[: max(1, data.count)]).any():
        out.append(("plots/separation/H", "H (mm)", COLORS[2], 1.5, lambda d: d.separation * 1e3))
    width = data.width_m
    if width is not None:
        out.append(
            (
                "plots/separation/W",
                "W (mm)",
                GREY,
                1.0,
                lambda d: np.full(len(d.force), width * 1e3),
            )
        )
    return out


def log_series_styles(rec: Any, series: list[Series]) -> None:
    """The static line style (name, colour, width) of each plotted signal."""
    import rerun as rr

    for entity, label, color, width, _ in series:
        rec.log(entity, rr.SeriesLines(names=label, widths=width, colors=color), static=True)


def send_events(rec: Any, events: list[Any], force_at: list[float]) -> None:
    """Events as a text log and as markers on the force plot (at the first robot's force)."""
    import rerun as rr

    ev_t = rr.TimeColumn("time", duration=[e.t_s for e in events])
    texts = [f"{e.name} " + " ".join(f"{k}={v}" for k, v in e.values.items()) for e in events]
    levels = ["ERROR" if e.level >= 2 else "WARN" if e.level == 1 else "INFO" for e in events]
    rec.send_columns("events", indexes=[ev_t], columns=rr.TextLog.columns(text=texts, level=levels))
    rec.log(
        "plots/force/events",
        rr.SeriesPoints(names="events", markers="diamond", marker_sizes=6),
        static=True,
    )
    rec.send_columns(
        "plots/force/events", indexes=[ev_t], columns=rr.Scalars.columns(scalars=force_at)
    )


def replay(log: Path, save: Path) -> Path:
    """Write a log as a Rerun recording (.rrd) to `save`."""
    rec, data = open_stream(log)
    rec.save(str(save))
    send(rec, data, log)
    rec.disconnect()
    return save
