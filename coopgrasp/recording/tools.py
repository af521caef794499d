"""`coopgrasp log info` and `coopgrasp log recover`: look into and repair MCAP logs.

Both read through `recording/scan.py`, which checks every chunk's CRC and skips what is
damaged, so a flipped byte costs one chunk, never the rest of the file, and never comes out as
a corrupt message.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coopgrasp.recording.scan import (
    Attachment,
    Channel,
    DecompressionBombError,
    Message,
    Metadata,
    NotMcapError,
    ScanReport,
    Schema,
    iter_chunk,
    scan,
)

__all__ = ["DecompressionBombError", "LogInfo", "NotMcapError", "log_info", "recover"]


@dataclass
class LogInfo:
    """What a log holds."""

    path: Path
    finalized: bool  # has an intact summary section (closed properly)
    profile: str
    library: str
    topics: dict[str, tuple[str, int]] = field(default_factory=dict)  # topic -> (type, count)
    start_ns: int | None = None
    end_ns: int | None = None
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: list[str] = field(default_factory=list)
    damage: list[str] = field(default_factory=list)  # what a scan skipped, one line each
    mismatches: list[str] = field(default_factory=list)  # summary counts that disagree
    orphans: int = 0  # intact messages whose channel definition was lost
    dropped: list[str] = field(default_factory=list)  # recover: what the source lost

    @property
    def messages(self) -> int:
        """Total number of messages."""
        return sum(c for _, c in self.topics.values())

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message."""
        return 0.0 if self.start_ns is None else (self.end_ns - self.start_ns) * 1e-9

    @property
    def damaged_tail(self) -> str | None:
        """Why a linear read could not take every byte (None: it did)."""
        return "; ".join(self.damage) or None


def _records(path: Path, report: ScanReport) -> Iterator[object]:
    """Every intact record (chunks expanded), in file order, one at a time: a log of any
    size is read in the memory of one chunk."""
    for item in scan(path, report):
        if isinstance(item, bytes):
            yield from iter_chunk(item)
        else:
            yield item


def _info(path: Path, report: ScanReport, records: Iterable[object]) -> LogInfo:
    info = LogInfo(path, False, "", "")
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    counts: dict[int, int] = {}
    for r in records:
        if isinstance(r, Schema):
            schemas.setdefault(r.id, r.name)
        elif isinstance(r, Channel):
            channels.setdefault(r.id, (r.topic, schemas.get(r.schema_id, "")))
        elif isinstance(r, Message):
            if r.channel_id not in channels:
                info.orphans += 1
                continue
            counts[r.channel_id] = counts.get(r.channel_id, 0) + 1
            info.start_ns = r.log_time if info.start_ns is None else min(info.start_ns, r.log_time)
            info.end_ns = r.log_time if info.end_ns is None else max(info.end_ns, r.log_time)
        elif isinstance(r, Metadata):
            info.metadata[r.name] = dict(r.metadata)
        elif isinstance(r, Attachment):
            info.attachments.append(r.name)
    for cid, (topic, msg_type) in channels.items():
        info.topics[topic] = (msg_type, counts.get(cid, 0))
    info.finalized, info.profile, info.library = report.finalized, report.profile, report.library
    info.damage = list(report.damage)
    if report.finalized:
        if report.summary_messages is not None and report.summary_messages != sum(counts.values()):
            info.mismatches.append(
                f"the summary counts {report.summary_messages} messages, the file holds "
                f"{sum(counts.values())} intact ones"
            )
        for cid, stated in sorted(report.summary_channel_counts.items()):
            if counts.get(cid, 0) != stated and cid in channels:
                info.mismatches.append(
                    f"{channels[cid][0]}: the summary counts {stated}, the file holds "
                    f"{counts.get(cid, 0)}"
                )
    return info


def log_info(path: str | Path) -> LogInfo:
    """Topics, counts, time span, metadata and attachments of a log, counted from its intact
    records (a cut-short or damaged file too); raises NotMcapError for a file that is not MCAP.
    """
    path = Path(path)
    report = ScanReport()
    return _info(path, report, _records(path, report))


def _copy(records: Iterable[object], w: Any) -> int:
    """Write every record to the mcap Writer `w` under fresh ids; returns the messages left
    out because their channel was never defined."""
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    orphans = 0
    for r in records:
        if isinstance(r, Schema) and r.id not in schema_ids:
            schema_ids[r.id] = w.register_schema(r.name, r.encoding, r.data)
        elif isinstance(r, Channel) and r.id not in channel_ids:
            sid = schema_ids.get(r.schema_id, 0)
            channel_ids[r.id] = w.register_channel(r.topic, r.message_encoding, sid, r.metadata)
        elif isinstance(r, Message):
            if r.channel_id not in channel_ids:
                orphans += 1
                continue
            cid = channel_ids[r.channel_id]
            w.add_message(cid, r.log_time, r.data, r.publish_time, r.sequence)
        elif isinstance(r, Attachment):
            w.add_attachment(r.create_time, r.log_time, r.name, r.media_type, r.data)
        elif isinstance(r, Metadata):
            w.add_metadata(r.name, r.metadata)
    return orphans


def recover(src: str | Path, dst: str | Path, *, chunk_size: int = 128 * 1024) -> LogInfo:
    """Copy every intact record of `src` into a finalized, indexed `dst`; the returned info
    (of `dst`) lists in `dropped` what the source lost.

    Chunks whose CRC fails are skipped and every intact chunk after them kept; messages on a
    channel whose definition was lost are counted as dropped. Raises NotMcapError, ValueError
    (dst is src; DecompressionBombError, a file whose chunks inflate past the scan's bound)
    or OSError (dst cannot be written; a partial dst is removed)."""
    from mcap.writer import CompressionType, Writer

    src, dst = Path(src), Path(dst)
    if dst.exists() and src.resolve() == dst.resolve():
        raise ValueError("write the recovered log to another file")
    report = ScanReport()
    records = _records(src, report)
    first = next(records, None)  # the scan has read the header by its first record
    if first is not None:
        records = itertools.chain([first], records)
    created = not dst.exists()
    try:
        with open(dst, "wb") as out:
            w = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            w.start(profile=report.profile or "ros2", library=report.library or "coopgrasp")
            orphans = _copy(records, w)
            w.finish()
            out.flush()
            if dst.is_file():
                os.fsync(out.fileno())
    except (OSError, DecompressionBombError):
        if created and dst.is_file():
            dst.unlink(missing_ok=True)
        raise
    dropped = list(report.damage)
    if orphans:
        dropped.append(f"{orphans} intact messages on channels whose definition was damaged")
    info = log_info(dst)
    info.dropped = dropped
    return info
