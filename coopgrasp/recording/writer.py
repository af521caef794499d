"""MCAP writer for ROS 2 (CDR) messages: schemas, channels, metadata and attachments.

A log is written to `<name>.partial`, created exclusively and locked while its writer lives,
and renamed to its final name at the first flush (when it holds a readable header): a run
killed before that leaves nothing under the final name, and the next run reports the leftover
(`leftover_partials`); a run killed after it leaves a log `coopgrasp log recover` reads up to
its last flush.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import stat
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.well_known import SchemaEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic

from coopgrasp import __version__
from coopgrasp.recording.mcap_chunk import ChunkAccess, compact_chunk_indexes
from coopgrasp.recording.ros2msg import schema_name, schema_text


class _BlockIndex(MessageIndex):
    """A chunk's message index of one channel, its (log time, offset) pairs kept in numpy blocks
    and written as one byte string (mcap's own writes each pair with two struct calls, which
    was half of the writer's time). Pairs that mcap's add_message appends to `records` join
    them; offsets grow with write order, so sorting by offset restores it."""

    def __init__(self, channel_id: int) -> None:
        super().__init__(channel_id=channel_id, records=[])
        self.blocks: list[np.ndarray] = []

    def write(self, stream: Any) -> None:
        parts = list(self.blocks)
        if self.records:
            parts.append(np.asarray(self.records, dtype=np.uint64).reshape(-1, 2))
        pairs = np.concatenate(parts) if parts else np.zeros((0, 2), np.uint64)
        if self.records and self.blocks:
            pairs = pairs[np.argsort(pairs[:, 1], kind="stable")]
        data = pairs.astype("<u8").tobytes()
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(data))
        stream.write(data)
        stream.finish_record()


_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


PARTIAL_SUFFIX = ".partial"


def partial_path(path: Path) -> Path:
    """Where the log `path` is written until its first flush."""
    return path.with_name(path.name + PARTIAL_SUFFIX)


def leftover_partials(directory: Path, reserved_s: float = 60.0) -> list[Path]:
    """`.partial` logs in `directory` whose writer is gone (a run that died before its first
    flush: no tick of it was written). A live writer holds a lock on its own; an empty one
    younger than `reserved_s` is a name another run has just reserved."""
    import time

    found = []
    with contextlib.suppress(OSError):
        for p in sorted(directory.glob("*" + PARTIAL_SUFFIX)):
            if not_a_file(p) is not None:
                continue
            try:
                fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
            except OSError:
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                st = os.fstat(fd)
                if st.st_size or time.time() - st.st_mtime > reserved_s:
                    found.append(p)
            except OSError:  # locked: its run is still writing it
                pass
            finally:
                os.close(fd)
    return found


def _lock_soon(fd: int, tries: int = 50, pause_s: float = 0.01) -> bool:
    """Lock `fd` exclusively, trying for about half a second: another run's probe (is the
    name held?) takes the lock for an instant; a writer holds it for its whole run."""
    import time

    for _ in range(tries):
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except OSError:
            time.sleep(pause_s)
    return False


def _claim(partial: Path) -> int:
    """Open `partial` for this writer alone: created exclusively, or an empty one nobody holds
    (the reservation of a default log name, or nothing a dead run wrote); locked while the
    writer lives, which tells a later run it is alive. FileExistsError otherwise."""
    try:
        fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        what = not_a_file(partial)
        if what is not None:
            raise FileExistsError(errno.EEXIST, f"it is {what}", str(partial)) from None
        fd = os.open(partial, os.O_WRONLY | os.O_NONBLOCK)
        if not _lock_soon(fd):
            os.close(fd)
            raise FileExistsError(errno.EEXIST, "a run is writing it", str(partial)) from None
        if os.fstat(fd).st_size:
            os.close(fd)
            raise FileExistsError(errno.EEXIST, "left by a run that died", str(partial)) from None
        return fd
    if not _lock_soon(fd):  # made by us: only a probe holds it, for an instant
        os.close(fd)
        raise FileExistsError(errno.EEXIST, "a run is writing it", str(partial))
    return fd


def not_a_file(path: Path) -> str | None:
    """What `path` is when it exists and is not a regular file (nor a link to one): "a
    folder", "a FIFO (named pipe)", "a character device", ...; None for a regular file or
    nothing there. Never opens it (opening a FIFO blocks until someone reads it)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:  # nothing there (or a dangling link: the log replaces the link)
        return None
    if stat.S_ISREG(mode):
        return None
    for test, what in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return what
    return "not a regular file"


class LogClaimed(Exception):
    """The log's name is held by another run, or something left in its place is in the way;
    the message says which (and what to do)."""


def reserve_log(path: Path, *, force: bool = False, reserved_s: float = 60.0) -> None:
    """Claim the final name `path` for one run before it starts: its `.partial` is created
    exclusively (O_EXCL; the run's writer takes it over, locks it, and renames it to `path` at
    its first flush), and only then is `path` itself looked at, so of two runs onto one name
    exactly one gets it, whatever their timing. LogClaimed when another run holds the name
    (its `.partial` exists and is locked by a writer, or was reserved less than `reserved_s`
    ago; or `path` is locked by the writer of a run in progress, even with `force`), when a
    dead run's `.partial` is in the way, or when `path` exists and `force` is not given.
    OSError when the folder cannot be written. The reservation is released at exit if no
    writer has taken it over."""
    partial = partial_path(path)
    partial.parent.mkdir(parents=True, exist_ok=True)  # `-o new/run.mcap` makes its folder
    for _ in range(100):  # another claim may come and go meanwhile (it was refused): again
        try:
            fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            break
        except FileExistsError:
            pass
        try:
            _reclaim_stale(partial, path, reserved_s)  # LogClaimed unless it is stale
            fd = os.open(partial, os.O_WRONLY | os.O_NONBLOCK)
        except FileNotFoundError:
            continue
        os.utime(fd)  # young again: another run now sees it claimed
        break
    else:
        raise LogClaimed(f"{path} is being claimed by other runs over and over: try again")
    try:
        st = os.fstat(fd)
    finally:
        os.close(fd)
    try:
        if _locked(path):
            raise LogClaimed(
                f"{path} is being written by another run (its writer holds it): wait for that "
                "run to end, or choose another --out"
            )
        if path.exists() and not force:
            raise LogClaimed(
                f"{path} exists; pass --force to overwrite it, or choose another --out"
            )
    except BaseException:
        _release(partial, (st.st_dev, st.st_ino, st.st_ctime_ns))
        raise
    release_at_exit(path)


def release_at_exit(path: Path) -> None:
    """At this process's exit, remove the reservation of the log `path` (its empty
    `.partial`) if no writer has taken it over: a run that ends before its writer starts
    leaves no claim behind. A reservation another run has made since is never touched."""
    import atexit

    partial = partial_path(path)
    with contextlib.suppress(OSError):
        st = os.lstat(partial)
        atexit.register(_release, partial, (st.st_dev, st.st_ino, st.st_ctime_ns))


def _reclaim_stale(partial: Path, path: Path, reserved_s: float) -> None:
    """`partial` exists: return if it is a stale reservation (empty, unlocked, older than
    `reserved_s`: a run that died before its writer started), else LogClaimed saying why."""
    import time

    what = not_a_file(partial)
    if what is not None:
        raise LogClaimed(f"{partial} is {what}, in the way of the log {path}: remove it")
    fd = os.open(partial, os.O_RDONLY | os.O_NONBLOCK)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise LogClaimed(
                f"{path} is being written by another run (its {partial.name} is locked): wait "
                "for that run to end, or choose another --out"
            ) from None
        st = os.fstat(fd)
    finally:
        os.close(fd)
    if st.st_size:
        raise LogClaimed(
            f"{partial} was left by a run that died: `coopgrasp log recover {partial} OUT.mcap` "
            "reads it; delete it to write a log under this name"
        )
    age = time.time() - st.st_mtime
    if age < reserved_s:
        raise LogClaimed(
            f"another run has just claimed {path} ({partial.name}, {age:.1f} s ago): wait for "
            f"it, or choose another --out (if no run is starting, delete {partial})"
        )


def _locked(path: Path) -> bool:
    """Whether `path` is a regular file a live writer holds locked (a run in progress)."""
    if not_a_file(path) is not None:
        return False
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # and with it the lock just taken
    return False


def _release(partial: Path, identity: tuple[int, int, int]) -> None:
    """Remove the reservation `partial` if it is still ours and untouched: the same file
    (device, inode, change time), empty, and not locked by a writer."""
    with contextlib.suppress(OSError):
        st = os.lstat(partial)
        if (st.st_dev, st.st_ino, st.st_ctime_ns) != identity or st.st_size:
            return
        fd = os.open(partial, os.O_RDONLY | os.O_NONBLOCK)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            partial.unlink()
        finally:
            os.close(fd)


class LogWriter:
    """Writes ROS 2 messages (given as dicts) to an MCAP file with profile `ros2`."""

    def __init__(
        self, path: Path, *, chunk_size: int = 128 * 1024, compression: str = "zstd"
    ) -> None:
        self.path = Path(path)
        self.partial = partial_path(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        what = not_a_file(self.path)
        if what is not None:  # a FIFO would block this open() until someone reads it
            raise OSError(f"it is {what}, not a regular file")
        self._file: BinaryIO = os.fdopen(_claim(self.partial), "wb")
        self.published = False  # renamed to its final name
        self._chunk_size = chunk_size
        self._mcap = McapWriter(
            self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression]
        )
        self._mcap.start(profile="ros2", library=f"coopgrasp {__version__}")
        self._chunk_access = ChunkAccess.of(self._mcap)
        compact_chunk_indexes(self._mcap)  # the summary's indexes encoded: a long log's are many
        self._schemas: dict[str, tuple[int, Any]] = {}
        self._channels: dict[str, tuple[int, Any]] = {}
        self._seq: dict[int, int] = {}
        self.messages = 0
        self.finished = False

    def channel(self, topic: str, msg_type: str) -> int:
        """Register (once) a topic of a message type like 'geometry_msgs/PointStamped'."""
        if topic in self._channels:
            return self._channels[topic][0]
        if msg_type not in self._schemas:
            name = schema_name(msg_type)
            text = schema_text(msg_type)
            sid = self._mcap.register_schema(name, SchemaEncoding.ROS2, text.encode())
            self._schemas[msg_type] = (sid, serialize_dynamic(name, text)[name])
        sid, encoder = self._schemas[msg_type]
        cid = self._mcap.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
        self._channels[topic] = (cid, encoder)
        self._seq[cid] = 0
        return cid

    def write(self, topic: str, message: dict, t_ns: int) -> None:
        """Encode (mcap-ros2-support) and write one message at log time `t_ns` (ns)."""
        self.write_cdr(self._channels[topic][0], self._channels[topic][1](message), t_ns)

    def write_cdr(self, channel_id: int, data: bytes, t_ns: int) -> None:
        """Write one already CDR-encoded message at log time `t_ns` (ns)."""
        seq = self._seq[channel_id]
        self._mcap.add_message(
            channel_id=channel_id, log_time=t_ns, publish_time=t_ns, sequence=seq, data=data
        )
        self._seq[channel_id] = seq + 1
        self.messages += 1

    def write_ticks(self, streams: list[tuple[int, int, bytes]], t_ns: np.ndarray) -> None:
        """Write n ticks of fixed-size messages, one per stream per tick, in time order.

        `streams`: (channel id, message size, n messages back to back). The Message records of
        a whole batch are built in one numpy array (all sizes are fixed) and appended to the
        MCAP chunk with their index entries: about 1 us a message instead of mcap's ~8 us.
        Uses the mcap Writer's chunk builder (recording/mcap_chunk.py); without it, falls back to
        add_message.
        """
        n = len(t_ns)
        if n == 0:
            return
        if self._chunk_access is None:
            for k, t in enumerate(t_ns.tolist()):
                for cid, size, data in streams:
                    self.write_cdr(cid, data[k * size : (k + 1) * size], t)
            return
        block, starts = self._message_block(streams, t_ns)
        self._append_block(block, starts, [cid for cid, _, _ in streams], t_ns)

    def _message_block(
        self, streams: list[tuple[int, int, bytes]], t_ns: np.ndarray
    ) -> tuple[np.ndarray, list[int]]:
        """n ticks of Message records as one packed numpy array (a row a tick, a record per
        stream), and each stream's record offset within a row; advances the sequences."""
        n = len(t_ns)
        fields: list[tuple[str, str]] = []
        for j, (_, size, _) in enumerate(streams):
            fields += [
                (f"op{j}", "u1"),
                (f"len{j}", "<u8"),
                (f"ch{j}", "<u2"),
                (f"seq{j}", "<u4"),
                (f"log{j}", "<u8"),
                (f"pub{j}", "<u8"),
                (f"data{j}", f"V{size}"),
            ]
        dtype = np.dtype(fields)  # packed: MCAP records have no padding
        block = np.zeros(n, dtype)
        ticks = np.asarray(t_ns, dtype=np.uint64)
        for j, (cid, size, data) in enumerate(streams):
            block[f"op{j}"] = 0x05  # Message
            block[f"len{j}"] = 2 + 4 + 8 + 8 + size
            block[f"ch{j}"] = cid
            block[f"seq{j}"] = (self._seq[cid] + np.arange(n)) & 0xFFFFFFFF
            block[f"log{j}"] = ticks
            block[f"pub{j}"] = ticks
            # the payloads as a (n, size) byte view of the block: no void dtype to build
            offset = dtype.fields[f"data{j}"][1]
            dst = np.ndarray((n, size), np.uint8, block, offset, (dtype.itemsize, 1))
            dst[:] = np.frombuffer(data, np.uint8).reshape(n, size)
            self._seq[cid] += n
        return block, [dtype.fields[f"op{j}"][1] for j in range(len(streams))]

    def _append_block(
        self, block: np.ndarray, starts: list[int], channels: list[int], t_ns: np.ndarray
    ) -> None:
        """Append the block to the open chunk a chunk's worth at a time, with its message
        index entries and the statistics, closing each full chunk."""
        assert self._chunk_access is not None
        chunk, stats, finalize = (
            self._chunk_access.chunk,
            self._chunk_access.statistics,
            self._chunk_access.finalize,
        )
        n, per_tick = len(block), block.dtype.itemsize
        ticks = np.asarray(t_ns, dtype=np.uint64)
        times = ticks.tolist()  # first / last of each piece as ints
        k = 0
        while k < n:
            room = max(1, (self._chunk_size - chunk.count) // per_tick)
            m = min(n - k, room)
            base = chunk.count
            chunk.record_writer.write(block[k : k + m].tobytes())
            steps = np.arange(m, dtype=np.uint64) * np.uint64(per_tick)
            for cid, start in zip(channels, starts, strict=True):
                index = chunk.message_indices.get(cid)
                if not isinstance(index, _BlockIndex):
                    old = index
                    index = chunk.message_indices[cid] = _BlockIndex(cid)
                    if old is not None:  # pairs add_message wrote for this channel
                        index.records.extend(old.records)
                pairs = np.empty((m, 2), np.uint64)
                pairs[:, 0] = ticks[k : k + m]
                pairs[:, 1] = steps + np.uint64(base + start)
                index.blocks.append(pairs)
                stats.channel_message_counts[cid] += m
            first, last = times[k], times[k + m - 1]
            chunk.message_start_time = (
                first if chunk.num_messages == 0 else min(chunk.message_start_time, first)
            )
            chunk.message_end_time = max(chunk.message_end_time, last)
            chunk.num_messages += m * len(channels)
            stats.message_start_time = (
                first if stats.message_count == 0 else min(stats.message_start_time, first)
            )
            stats.message_end_time = max(stats.message_end_time, last)
            stats.message_count += m * len(channels)
            self.messages += m * len(channels)
            finalize()
            k += m

    def metadata(self, name: str, data: dict[str, str]) -> None:
        """Add a metadata record."""
        self._mcap.add_metadata(name, data)

    def attach(self, name: str, media_type: str, data: bytes, t_ns: int = 0) -> None:
        """Add an attachment (e.g. the resolved experiment YAML, a URDF)."""
        self._mcap.add_attachment(
            create_time=t_ns, log_time=t_ns, name=name, media_type=media_type, data=data
        )

    def flush(self) -> None:
        """Close the chunk in progress and push everything to the OS (survives a SIGKILL);
        the first flush gives the file its final name."""
        self._mcap.flush()
        if not self.published:
            self._publish()

    def _publish(self) -> None:
        # atomic: the final name shows a readable log or nothing (an existing regular file
        # there is replaced: refusing to overwrite a log is the caller's decision, before the
        # run; a device or a folder there is never replaced)
        what = not_a_file(self.path)
        if what is not None:
            raise OSError(f"it is {what}: not replaced by a log")
        os.replace(self.partial, self.path)
        self.published = True

    def finish(self) -> None:
        """Write the summary and footer and close the file; safe to call twice."""
        if not self.finished:
            self.finished = True
            try:
                self._mcap.finish()
                self._file.flush()
                if not self.published:
                    self._publish()
            finally:
                self._file.close()

    def abandon(self) -> None:
        """After a write error: try to finish, and close the file whatever happens (never
        flushed: nothing of it is worth keeping, it is removed)."""
        try:
            self.finish()
        except Exception:  # the file keeps every record flushed before the error
            if not self._file.closed:
                self._file.close()
            if not self.published:
                with contextlib.suppress(OSError):
                    self.partial.unlink()
