"""`coopgrasp run --view | --web | --connect URL`: the run streamed to Rerun while it happens.

A process of its own (this module's `__main__`, like the log's writer process) starts with the
command and opens its sink (servers, viewer) while the run is built; then it maps the loop's
History from its shared memory (the anonymous memory file's descriptor is sent to it over
their socket pair before the loop runs: the writer process maps the same one), and sends every
SEND_PERIOD_S the rows finished since, decimated to DISPLAY_HZ: the robots in 3-D (link
transforms from Pinocchio FK of the measured joints, geometry from the URDFs), the object, the
force arrows, forces against F_r, X_d / X_c / X, X_r, H against W, and the events (read as they
are written from the growing log's chunks). During the run it is at a lower priority than the
loop (VIEW_NICE): on busy cores the view lags, not the loop. The loop does nothing for it per
tick; it sends one message when the run ends. The plots use the replay's layout.
"""

from __future__ import annotations

import contextlib
import os
import socket
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

DISPLAY_HZ = 25.0  # rows a second sent to the viewer (a 1 kHz loop: every 40th tick)
START_TIMEOUT_S = 60.0  # the viewer process must be ready (viewer up, servers bound) by then
EVENTS_PERIOD_S = 1.0  # how often the growing log is read for new events
# how often the rows finished since are sent (4 updates a second): a send costs about the same
# whatever its rows (some 26 columns), so fewer, larger batches cost the machine less (0.125 s
# took twice the CPU, and the loop's machine shows it)
SEND_PERIOD_S = 0.25
# the robots' 3-D poses sent per batch at most: DISPLAY_HZ a second of wall time, what the
# viewer draws while it follows the run (a run faster than real time has more rows a batch;
# the plots get all of them)
POSES_PER_SEND = max(1, int(np.ceil(DISPLAY_HZ * SEND_PERIOD_S)))
# the live-view process's niceness once the run's scene is up (its start-up, while the run is
# built, at the command's own): the lowest, below the loop and the writer (recording.process
# WRITER_NICE = 10), whose flushes the loop waits for; the view only has to keep up on average
VIEW_NICE = 19


class LiveError(Exception):
    """The live view cannot be started; the message says why."""


@dataclass
class LiveSink:
    """Where the live view goes (pickled to the live-view process as it starts)."""

    kind: str  # 'view' (native viewer here), 'web' (served from here) or 'connect'
    name: str  # experiment name (the recording's id)
    url: str | None = None  # --connect
    web_port: int = 9090
    grpc_port: int = 9876
    bind: str = "127.0.0.1"  # the address the servers started for it listen on (--bind)


@dataclass
class LiveSetup:
    """What the live view needs to know of the built run (pickled to it)."""

    rate_hz: float  # control rate
    robots: list[Any]  # recording.recorder.RobotLog per robot, in History column order
    urdfs: dict[str, str]  # URDF text per robot name (robots with a spec)
    approaches: list[tuple[float, float, float]]  # approach axis per robot (force arrows)
    object_size_m: tuple[float, float, float]  # the block's edges
    width_m: float | None  # W of the grasp pair
    with_true: bool  # the backend knows the true force (a simulator)
    log_path: str | None  # the log being written (events are read from it), if any
    history_shape: Any = None  # core.history.HistoryShape of the loop's shared History
    display_hz: float = DISPLAY_HZ


@dataclass
class LiveInfo:
    """What the live-view process reports once its sink is up."""

    where: str  # 'the Rerun viewer', 'rerun+http://...', or the web page's URL
    page_url: str | None = None
    grpc_url: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


class LiveView:
    """The loop process's handle on the live-view process.

    Started in two steps, so that its URL is printed before the run is built: `LiveView(sink)`
    starts the process and its sink (servers bound, viewer up); `start(setup, history)` hands it
    the built run and the descriptor of its shared History, and returns once it has mapped it.
    """

    def __init__(self, sink: LiveSink) -> None:
        from coopgrasp.recording.process import child_command

        ours, theirs = socket.socketpair()
        try:
            self._proc = subprocess.Popen(
                child_command("coopgrasp.replay.live", str(theirs.fileno())),
                pass_fds=(theirs.fileno(),),
                stdin=subprocess.DEVNULL,
                # its own process group, so Ctrl-C stops the loop, which then ends this
                # process; not its own session: with Linux's autogroups a new session is a
                # scheduling group of its own, as heavy as the loop's, whatever its nice value
                process_group=0,
                env={**os.environ, "RUST_LOG": os.environ.get("RUST_LOG", _quiet())},
            )
        finally:
            theirs.close()
        self._conn = Connection(ours.detach())
        self.rows_sent = 0  # rows the live view sent (told when the run ends)
        self.info: LiveInfo = self._ask(("sink", sink), "started")

    def _ask(self, message: tuple[str, Any], what: str, fd: int = -1) -> Any:
        """Send a message (and a descriptor) and wait for the answer; LiveError if it fails.
        On any failure, or Ctrl-C meanwhile, the live-view process is ended."""
        from multiprocessing.reduction import send_handle

        try:
            self._conn.send(message)
            if fd >= 0:
                send_handle(self._conn, fd, self._proc.pid)
            if not self._conn.poll(START_TIMEOUT_S):
                raise LiveError(f"the live view has not {what} within {START_TIMEOUT_S:.0f} s")
            try:
                kind, arg = self._conn.recv()
            except (EOFError, OSError):
                raise LiveError(f"the live-view process ended before it had {what}") from None
            if kind == "error":
                raise LiveError(arg)
            return arg
        except BaseException as exc:  # not to outlive us
            self.close(timeout_s=5.0 if isinstance(exc, Exception) else 0.0)
            raise

    def start(self, setup: LiveSetup, history: Any) -> None:
        """Hand the live view the built run and its History (made by `History.shared`, before
        the loop: the writer process maps the same one); returns once it is mapped there."""
        if history.shared_fd < 0:
            raise LiveError("the live view needs the run's History in shared memory")
        setup.history_shape = history.shape
        self._ask(("scene", setup), "mapped the run", fd=history.shared_fd)

    def stop(self, ticks: int, events: list[Any], timeout_s: float = 30.0) -> str | None:
        """Send the rest of the run (rows up to `ticks`, every event); returns a problem to
        report (None: all sent). `rows_sent` then holds the rows the view sent in all."""
        try:
            self._conn.send(("stop", (ticks, list(events))))
            if not self._conn.poll(timeout_s):
                return "the live view did not finish sending in time"
            kind, arg = self._conn.recv()
        except (EOFError, OSError):
            return "the live-view process ended during the run"
        if kind == "error":
            return str(arg)
        self.rows_sent = int(arg)
        return None

    @property
    def pid(self) -> int:
        """The live-view process's id."""
        return self._proc.pid

    def wait(self) -> None:
        """Block until the live-view process ends (a web server: until Ctrl-C)."""
        self._proc.wait()

    def close(self, timeout_s: float = 10.0) -> None:
        """End the live-view process: it ends when its pipe closes (a viewer it started keeps
        running); after `timeout_s` it is terminated."""
        with contextlib.suppress(OSError):
            self._conn.close()
        for stop in (None, self._proc.terminate, self._proc.kill):
            if stop is not None:
                stop()
            try:
                self._proc.wait(timeout=timeout_s if stop is None else 5.0)
                return
            except subprocess.TimeoutExpired:
                continue
        self._proc.wait()


def share_history(runtime: Any) -> None:
    """Give the run a History in shared memory if it has none; the runner's writer process then
    maps this same one (pipeline.runner.open_recorder), so the live view sees every row."""
    from coopgrasp.core.history import History

    if runtime.history.shared_path is None:
        runtime.history = History.shared(runtime.history.shape)


def setup_for(runtime: Any, log_path: Path | None) -> LiveSetup:
    """The live view's setup for a built run whose log (if any) goes to `log_path`."""
    from coopgrasp.recording.recorder import RobotLog

    exp = runtime.experiment
    robots = [
        RobotLog(
            name=name,
            joint_names=list(entry.spec.actuated_joints) if entry.spec is not None else [],
            spec=entry.spec,
            base_position_m=entry.base.position_m,
            base_rpy_rad=entry.base.rpy_rad,
            approach=tuple(entry.approach_axis),
        )
        for name, entry in exp.robots.items()
    ]
    return LiveSetup(
        rate_hz=exp.rate_hz,
        robots=robots,
        urdfs={
            r.name: runtime.attachments[f"{r.name}.urdf"].decode()
            for r in robots
            if f"{r.name}.urdf" in runtime.attachments
        },
        approaches=[tuple(float(v) for v in ch.approach) for ch in runtime.channels],
        object_size_m=tuple(exp.object.shape.size_m),
        width_m=runtime.grasp_width_m,
        with_true=runtime.simulated,
        log_path=str(log_path) if log_path is not None else None,
    )


def _quiet() -> str:
    from coopgrasp.replay.viewer import QUIET_RUST_LOG

    return QUIET_RUST_LOG


# --- the live-view process ---------------------------------------------------------------------

_RECORD = struct.Struct("<BQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 0x03, 0x04, 0x05, 0x06, 0x07
MAGIC = b"\x89MCAP0\r\n"


class EventTail:
    """New /events messages of an MCAP file that is still being written: each call reads only
    the complete records appended since the last one; of the chunks, only those whose message
    indexes name /events (or a channel not yet known) are decompressed, each once."""

    def __init__(self, path: Path) -> None:
        from coopgrasp.recording.fastread import Messages
        from coopgrasp.recording.scan import InflationBudget

        self.path = path
        self.pos = len(MAGIC)
        self.budget = InflationBudget(0, path)  # grows with the file read
        self.msgs = Messages()
        self.events_id: int | None = None
        self.decode: Any = None
        self.chunks_read = 0  # chunks decompressed so far

    def _string(self, buf: bytes, pos: int) -> tuple[str, int]:
        (n,) = _U32.unpack_from(buf, pos)
        return buf[pos + 4 : pos + 4 + n].decode(), pos + 4 + n

    def _records(self, buf: bytes, out: list[bytes]) -> None:
        pos = 0
        while pos + 9 <= len(buf):
            op, length = _RECORD.unpack_from(buf, pos)
            body, pos = pos + 9, pos + 9 + length
            if op == OP_MESSAGE and self.events_id is not None:
                if _U16.unpack_from(buf, body)[0] == self.events_id:
                    out.append(buf[body + 22 : pos])
            elif op == OP_CHANNEL:
                cid, sid = _U16.unpack_from(buf, body)[0], _U16.unpack_from(buf, body + 2)[0]
                topic, _ = self._string(buf, body + 4)
                self.msgs.channels[cid] = (topic, sid)
                if topic == "/events":
                    self.events_id = cid
            elif op == OP_SCHEMA:
                sid = _U16.unpack_from(buf, body)[0]
                name, p = self._string(buf, body + 2)
                _, p = self._string(buf, p)
                (n,) = _U32.unpack_from(buf, p)
                self.msgs.schemas[sid] = (name, buf[p + 4 : p + 4 + n])

    def _indexed(self, buf: bytes, pos: int) -> tuple[set[int], int | None]:
        """Channel ids of the message index records from `pos`, and where the record after
        them starts (None: the buffer ends before that record is whole)."""
        channels: set[int] = set()
        while pos + 9 <= len(buf):
            op, length = _RECORD.unpack_from(buf, pos)
            if op != OP_MESSAGE_INDEX:
                return channels, pos
            if pos + 9 + length > len(buf):
                return channels, None
            channels.add(_U16.unpack_from(buf, pos + 9)[0])
            pos += 9 + length
        return channels, None

    def _chunk(self, buf: bytes, body: int, out: list[bytes]) -> None:
        """The records of the chunk whose body starts at `body`, decompressed (never past its
        declared size, and within the scan's inflation budget for the file read so far; a
        chunk that does not decompress to its size is skipped)."""
        from coopgrasp.recording.scan import MAX_CHUNK_BYTES, InflateError, inflate

        p = body + 24 + 4
        compression, p = self._string(buf, p)
        (n,) = _U64.unpack_from(buf, p)
        (size,) = _U64.unpack_from(buf, body + 16)
        if size > MAX_CHUNK_BYTES:
            return
        self.budget.grow(self.pos + len(buf))
        self.budget.charge(size, self.pos + body - 9)
        try:
            data = inflate(compression, buf[p + 8 : p + 8 + n], size)
        except InflateError:
            return
        self.chunks_read += 1
        self._records(data, out)

    def poll(self) -> list[Any]:
        """EventRecords written since the last call."""
        from coopgrasp.core.records import EventRecord
        from coopgrasp.recording.fastread import decoder_for

        try:
            with open(self.path, "rb") as f:
                f.seek(self.pos)
                buf = f.read()
        except OSError:
            return []
        raw: list[bytes] = []
        pos = 0
        while pos + 9 <= len(buf):
            op, length = _RECORD.unpack_from(buf, pos)
            end = pos + 9 + length
            if end > len(buf):
                break  # still being written
            if op == OP_CHUNK:
                # its message indexes follow it: which channels it holds (the channel records
                # come early, /events among them: then only chunks with events are read)
                channels, after = self._indexed(buf, end)
                if after is None:
                    break  # its indexes are still being written
                if self.events_id is None or not channels or self.events_id in channels:
                    self._chunk(buf, pos + 9, raw)
                end = after
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                self._records(buf[pos:end], raw)
            pos = end
        self.pos += pos
        if not raw:
            return []
        if self.decode is None:
            self.decode = decoder_for(self.msgs, "/events")
        out = []
        for payload in raw:
            msg = self.decode(payload)
            t = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) / 1e9
            for st in msg.status:
                values = {kv.key: kv.value for kv in st.values}
                out.append(EventRecord(t, st.name, int(st.level), values))
        return out


def _spread(ks: np.ndarray, n: int) -> np.ndarray:
    """At most n of the rows ks, evenly spread, the last one always among them."""
    if len(ks) <= n:
        return ks
    return ks[np.unique(np.linspace(len(ks) - 1, 0, n).round().astype(int))]


class _Rows:
    """History rows at the given ticks, under the History's field names."""

    def __init__(self, h: Any, ks: np.ndarray, width_m: float | None) -> None:
        self.force = h.force[ks]
        self.force_true = h.force_true[ks]
        self.force_ref = h.force_ref[ks]
        self.x_d, self.x_c, self.x = h.x_d[ks], h.x_c[ks], h.x[ks]
        self.x_r = h.x_r[ks]
        self.separation = h.separation[ks]
        self.width_m = width_m
        self.count = len(ks)


class _Feed:
    """The live view's side: a recording stream with a sink, fed from the History."""

    def __init__(self, sink: LiveSink) -> None:
        """The recording stream and its sink: servers bound, viewer up or reached."""
        import rerun as rr

        from coopgrasp.replay import viewer

        self.rr = rr
        self.history: Any = None  # the loop's, once `scene` has mapped it
        self.rows_sent = 0
        self.rec = rr.RecordingStream(
            "coopgrasp", recording_id=f"{sink.name}-live-{time.strftime('%Y%m%dT%H%M%S')}"
        )
        self.page_server: subprocess.Popen | None = None  # the web viewer's HTTP server
        if sink.kind == "web":
            viewer.check_ports(sink.bind, sink.web_port, sink.grpc_port)
            grpc_url = viewer.serve_grpc(self.rec, sink.bind, sink.grpc_port)
            self.page_server = viewer.start_web_viewer(sink.bind, sink.web_port, grpc_url)
            page = viewer.web_page(sink.bind, sink.web_port, grpc_url)
            self.info = LiveInfo(page, page_url=page, grpc_url=grpc_url)
        elif sink.kind == "connect":
            url, host, port = viewer.proxy_url(sink.url or "")
            if not viewer.listening(host, port, 2.0):
                raise viewer.ViewerError(f"nothing listens at {url}: start a viewer there first")
            self.rec.connect_grpc(url)
            self.info = LiveInfo(url)
        else:  # the native viewer here, on grpc_port (Rerun's 9876: a running one is reused)
            viewer.start_viewer(sink.grpc_port, bind=sink.bind)
            self.rec.connect_grpc(f"rerun+http://127.0.0.1:{sink.grpc_port}/proxy")
            self.info = LiveInfo(f"the Rerun viewer on port {sink.grpc_port}")

    def scene(self, setup: LiveSetup, fd: int) -> None:
        """The run's scene (robots, object, plot styles) and its History, mapped from the
        descriptor the loop passed (our own mapping: the loop drops its descriptor once the
        writer has mapped it too)."""
        from coopgrasp.core.history import History

        self.setup = setup
        try:
            history = History.attach(setup.history_shape, Path(f"/proc/self/fd/{fd}"))
        finally:
            with contextlib.suppress(OSError):
                os.close(fd)
        self._static()
        self.next_k = 0
        self.rows_sent = 0
        self.every = max(1, int(round(setup.rate_hz / setup.display_hz)))
        self.events = EventTail(Path(setup.log_path)) if setup.log_path else None
        self.sent_events = 0
        self.last_events = 0.0
        self.seen: list = []  # every event so far (the viewer redraws them all)
        self.history = history

    def _static(self) -> None:
        from coopgrasp.recording.tf import RobotTf
        from coopgrasp.replay.rerun import (
            COLORS,
            _blueprint,
            _entity_paths,
            _log_geometry,
            log_series_styles,
            plot_series,
        )

        rr, rec, s = self.rr, self.rec, self.setup
        names = [r.name for r in s.robots]
        rec.send_blueprint(_blueprint(names))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.tfs: list[tuple[int, Any, list[str]]] = []
        for i, robot in enumerate(s.robots):
            urdf = s.urdfs.get(robot.name)
            if robot.spec is None or urdf is None:
                continue
            rtf = RobotTf(robot, urdf)
            static = rtf.static()
            movable = [(f"{robot.name}/{p}", f"{robot.name}/{c}") for p, c in rtf.movable]
            edges = [(t["header"]["frame_id"], t["child_frame_id"]) for t in static] + movable
            paths = _entity_paths(edges)
            for t in static:
                tr, q = t["transform"]["translation"], t["transform"]["rotation"]
                rec.log(
                    paths[t["child_frame_id"]],
                    rr.Transform3D(
                        translation=[tr["x"], tr["y"], tr["z"]],
                        quaternion=[q["x"], q["y"], q["z"], q["w"]],
                    ),
                    static=True,
                )
            # meshes from the robot's files (the live view has no log attachments to read)
            _log_geometry(rr, rec, urdf, robot.name, paths, COLORS[i % len(COLORS)], {})
            self.tfs.append((i, rtf, [paths[c] for _, c in movable]))
        rec.log(
            "world/object",
            rr.Boxes3D(
                half_sizes=[[v / 2 for v in s.object_size_m]],
                colors=[(235, 235, 220)],
                fill_mode="solid",
            ),
            static=True,
        )
        shape = type("Shape", (), {"separation": np.zeros(1), "width_m": s.width_m, "count": 1})
        self.series = plot_series(names, s.with_true, shape)
        log_series_styles(rec, self.series)

    def _written(self) -> int:
        """Ticks the loop has finished, gap and separation included (History.derived, kept in
        the shared block; the loop derives them once a flush period)."""
        return self.history.derived

    def push(self, upto: int | None = None) -> None:
        """Send the decimated ticks finished since the last call (all up to `upto` if given)."""
        h, rr, rec = self.history, self.rr, self.rec
        end = self._written() if upto is None else upto
        # a ring History holds its last rows only: ticks it has overwritten are skipped (kept
        # a flush period clear of the loop, which goes on writing while this reads)
        oldest = end - h.rows + (h.rows // 4 if h.ring else 0)
        if self.next_k < oldest:
            self.next_k = oldest + (self.next_k - oldest) % self.every
        ks = np.arange(self.next_k, end, self.every)
        if upto is not None and end > 0 and (ks.size == 0 or ks[-1] != end - 1):
            ks = np.append(ks, end - 1)  # the last row, so the view ends where the run did
        if ks.size == 0:
            return
        self.next_k = int(ks[-1]) + self.every
        self.rows_sent += len(ks)
        t_ns = h.t_ns[ks % h.rows]
        ks = ks % h.rows  # History rows from here on
        rows = _Rows(h, ks, self.setup.width_m)
        times = rr.TimeColumn("time", duration=t_ns / 1e9)
        for entity, _, _, _, values in self.series:
            rec.send_columns(
                entity, indexes=[times], columns=rr.Scalars.columns(scalars=values(rows))
            )
        rec.send_columns(
            "world/object",
            indexes=[times],
            columns=rr.Transform3D.columns(translation=h.object[ks]),
        )
        from coopgrasp.replay.rerun import COLORS

        for i, approach in enumerate(self.setup.approaches):
            vectors = rows.force[:, i : i + 1] * np.asarray(approach)[None, :] * 0.02
            rec.send_columns(
                f"world/forces/{self.setup.robots[i].name}",
                indexes=[times],
                columns=rr.Arrows3D.columns(
                    origins=rows.x[:, i] - vectors,
                    vectors=vectors,
                    colors=np.tile(COLORS[i % len(COLORS)], (len(ks), 1)),
                ),
            )
        self._poses(_spread(ks, POSES_PER_SEND))

    def _poses(self, ks: np.ndarray) -> None:
        """The robots' link transforms at rows `ks` (Pinocchio FK of the measured joints; a
        closed chain's passive joints solved: the live view's costliest part per row)."""
        h, rr, rec = self.history, self.rr, self.rec
        times = rr.TimeColumn("time", duration=h.t_ns[ks] / 1e9)
        for i, rtf, entities in self.tfs:
            trans = np.zeros((len(ks), len(entities), 3))
            quat = np.zeros((len(ks), len(entities), 4))
            for r, k in enumerate(ks):
                q, _ = rtf.kin.full_q(h.q[i][k])
                for j, (t, qq) in enumerate(rtf._relative(q, rtf.movable)):
                    trans[r, j], quat[r, j] = t, qq
            for j, entity in enumerate(entities):
                rec.send_columns(
                    entity,
                    indexes=[times],
                    columns=rr.Transform3D.columns(translation=trans[:, j], quaternion=quat[:, j]),
                )

    def send_events(self, events: list[Any]) -> None:
        from coopgrasp.replay.rerun import send_events

        new = events[self.sent_events :]
        if not new:
            return
        self.sent_events += len(new)
        h = self.history
        done = h.derived
        first, last = max(0, done - h.rows), max(done - 1, 0)  # the ticks held
        force = [
            float(h.force[h.slot(min(max(int(e.t_s * self.setup.rate_hz), first), last)), 0])
            for e in new
        ]
        send_events(self.rec, new, force)

    def poll_events(self) -> None:
        if self.events is None or time.monotonic() - self.last_events < EVENTS_PERIOD_S:
            return
        self.last_events = time.monotonic()
        from coopgrasp.recording.scan import DecompressionBombError

        try:
            got = self.events.poll()
        except DecompressionBombError:  # not the log this run writes: stop reading it
            self.events = None
            return
        if got:
            self.seen += got
            self.send_events(self.seen)


def _lower_priority(nice: int) -> None:
    """Every thread of this process to `nice` (on Linux a thread's nice value is its own, and
    the SDK's threads are running by then; threads started later inherit it)."""
    tasks = Path("/proc/self/task")
    for tid in [int(t.name) for t in tasks.iterdir()] if tasks.is_dir() else [0]:
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, tid, nice)


def _main(conn: Connection) -> None:
    from multiprocessing.reduction import recv_handle

    from coopgrasp.replay import viewer

    try:
        _, sink = conn.recv()
        try:
            feed = _Feed(sink)
        except (viewer.ViewerError, OSError, RuntimeError) as exc:
            conn.send(("error", str(exc)))
            return
        conn.send(("ready", feed.info))
    except (EOFError, OSError):  # the loop's process is gone (Ctrl-C as we started)
        return
    stopped = False
    while True:
        try:
            message = conn.recv() if conn.poll(SEND_PERIOD_S) else None
            if message is not None and message[0] == "scene":
                fd = recv_handle(conn)
                try:
                    feed.scene(message[1], fd)
                except (OSError, ValueError, RuntimeError) as exc:
                    conn.send(("error", f"the live view cannot map the run: {exc}"))
                    break
                _lower_priority(VIEW_NICE)  # the loop starts now
                conn.send(("ready", None))
        except (EOFError, OSError):
            break
        try:
            if message is not None and message[0] == "stop":
                ticks, events = message[1]
                if feed.history is not None:
                    feed.push(upto=ticks)
                    feed.send_events(events)
                feed.rec.flush(timeout_sec=20.0)
                stopped = True
                conn.send(("done", feed.rows_sent))
            if not stopped and feed.history is not None:
                feed.push()
                feed.poll_events()
        except RuntimeError as exc:  # the SDK: the viewer went away
            with contextlib.suppress(OSError):
                conn.send(("error", f"the live view lost its viewer ({str(exc).splitlines()[0]})"))
            break
    with contextlib.suppress(RuntimeError):
        feed.rec.flush(timeout_sec=5.0)
        feed.rec.disconnect()
    viewer.stop_process(feed.page_server)


if __name__ == "__main__":
    # run the importable module's copy, so what it pickles back names coopgrasp.replay.live
    from coopgrasp.replay import live as _live

    with contextlib.suppress(KeyboardInterrupt):
        _live._main(Connection(int(sys.argv[1])))
