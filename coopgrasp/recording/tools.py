"""`coopgrasp log info` and `coopgrasp log recover`: look into and repair MCAP logs."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader


@dataclass
class LogInfo:
    """What a log holds."""

    path: Path
    finalized: bool  # has a summary section (closed properly)
    profile: str
    library: str
    topics: dict[str, tuple[str, int]] = field(default_factory=dict)  # topic -> (type, count)
    start_ns: int | None = None
    end_ns: int | None = None
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[str] = field(default_factory=list)
    damaged_tail: str | None = None  # why a linear read stopped early

    @property
    def messages(self) -> int:
        """Total number of messages."""
        return sum(c for _, c in self.topics.values())

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message."""
        return 0.0 if self.start_ns is None else (self.end_ns - self.start_ns) * 1e-9


def _records(f) -> tuple[list[Any], str | None]:
    """Every complete record, in file order, and why reading stopped (None: at the end)."""
    out: list[Any] = []
    try:
        for rec in StreamReader(f, skip_magic=False).records:
            out.append(rec)
    except Exception as exc:  # a truncated or damaged tail ends the linear read
        return out, f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return out, None


def log_info(path: str | Path) -> LogInfo:
    """Topics, counts, time span, metadata and attachments of a log; works on a cut-short file."""
    from mcap.reader import make_reader

    path = Path(path)
    with open(path, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except Exception:
            summary = None
        f.seek(0)
        records, damaged = _records(f)
    header = next((r for r in records if type(r).__name__ == "Header"), None)
    profile, library = ("", "") if header is None else (header.profile, header.library)
    info = LogInfo(path, summary is not None, profile, library)
    schemas = {r.id: r.name for r in records if isinstance(r, Schema)}
    channels = {
        r.id: (r.topic, schemas.get(r.schema_id, "")) for r in records if isinstance(r, Channel)
    }
    counts: dict[int, int] = {}
    for r in records:
        if isinstance(r, Message):
            counts[r.channel_id] = counts.get(r.channel_id, 0) + 1
            info.start_ns = r.log_time if info.start_ns is None else min(info.start_ns, r.log_time)
            info.end_ns = r.log_time if info.end_ns is None else max(info.end_ns, r.log_time)
        elif isinstance(r, Metadata):
            info.metadata[r.name] = dict(r.metadata)
        elif isinstance(r, Attachment):
            info.attachments.append(r.name)
    for cid, (topic, msg_type) in channels.items():
        info.topics[topic] = (msg_type, counts.get(cid, 0))
    info.damaged_tail = damaged
    return info


def recover(src: str | Path, dst: str | Path, *, chunk_size: int = 128 * 1024) -> LogInfo:
    """Copy every complete record of `src` into a finalized, indexed `dst`."""
    from mcap.writer import CompressionType, Writer

    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise ValueError("write the recovered log to another file")
    with open(src, "rb") as f:
        records, _ = _records(f)
    header = next((r for r in records if type(r).__name__ == "Header"), None)
    with open(dst, "wb") as out:
        w = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        w.start(
            profile="ros2" if header is None else header.profile,
            library="coopgrasp" if header is None else header.library,
        )
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for r in records:
            if isinstance(r, Schema) and r.id not in schema_ids:
                schema_ids[r.id] = w.register_schema(r.name, r.encoding, r.data)
            elif isinstance(r, Channel) and r.id not in channel_ids:
                channel_ids[r.id] = w.register_channel(
                    r.topic, r.message_encoding, schema_ids.get(r.schema_id, 0), dict(r.metadata)
                )
            elif isinstance(r, Message) and r.channel_id in channel_ids:
                w.add_message(
                    channel_ids[r.channel_id], r.log_time, r.data, r.publish_time, r.sequence
                )
            elif isinstance(r, Attachment):
                w.add_attachment(r.create_time, r.log_time, r.name, r.media_type, r.data)
            elif isinstance(r, Metadata):
                w.add_metadata(r.name, dict(r.metadata))
        w.finish()
    return log_info(dst)
