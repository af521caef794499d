"""A fast linear MCAP message reader for our own analysis paths (report, replay).

mcap's Python reader parses each record through a byte stream object, about 20 us a message;
a 60 s log has ~700 000. This reader takes whole chunks from `recording/scan.py` (decompressed in C,
CRC-checked, damaged ones skipped) and walks the message records with `struct.unpack_from`,
keeping only the topics asked for. It reads cut-short and damaged files: every intact chunk.
Raises NotMcapError for a file that is not MCAP.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coopgrasp.recording.scan import (
    Attachment,
    Channel,
    Message,
    Metadata,
    NotMcapError,
    ScanReport,
    Schema,
    scan,
)

__all__ = ["Messages", "NotMcapError", "decoder_for", "read_messages"]

_RECORD = struct.Struct("<BQ")  # opcode, content length
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x03, 0x04, 0x05


@dataclass
class Messages:
    """Everything read: schemas, channels, messages per topic, metadata, attachments."""

    schemas: dict[int, tuple[str, bytes]] = field(default_factory=dict)  # id -> (name, text)
    channels: dict[int, tuple[str, int]] = field(default_factory=dict)  # id -> (topic, schema)
    times: dict[str, list[int]] = field(default_factory=dict)  # topic -> log times (ns)
    data: dict[str, list[bytes]] = field(default_factory=dict)  # topic -> CDR payloads
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    complete: bool = True  # False: the file ended in a damaged or truncated record
    stopped: str = ""  # why reading stopped early

    def schema_of(self, topic: str) -> tuple[str, bytes] | None:
        """(schema name, schema text) of a topic."""
        for sid_topic, sid in self.channels.values():
            if sid_topic == topic:
                return self.schemas.get(sid)
        return None


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    return buf[pos + 4 : pos + 4 + n].decode(), pos + 4 + n


def read_messages(path: str | Path, topics: set[str] | None = None) -> Messages:
    """Every message of `topics` (all if None), in file order, with its log time."""
    out = Messages()
    wanted: dict[int, str] = {}

    def channel(cid: int, topic: str, schema_id: int) -> None:
        out.channels[cid] = (topic, schema_id)
        if topics is None or topic in topics:
            wanted[cid] = topic
            out.times.setdefault(topic, [])
            out.data.setdefault(topic, [])

    def walk(buf: bytes) -> None:
        pos, end = 0, len(buf)
        unpack_record, unpack_message = _RECORD.unpack_from, _MESSAGE.unpack_from
        while pos + 9 <= end:
            op, length = unpack_record(buf, pos)
            body = pos + 9
            pos = body + length
            if op == OP_MESSAGE:
                cid = buf[body] | (buf[body + 1] << 8)
                topic = wanted.get(cid)
                if topic is not None:
                    log_time = unpack_message(buf, body)[2]
                    out.times[topic].append(log_time)
                    out.data[topic].append(buf[body + 22 : pos])
            elif op == OP_CHANNEL:
                cid, sid = _U16.unpack_from(buf, body)[0], _U16.unpack_from(buf, body + 2)[0]
                topic, _ = _string(buf, body + 4)
                channel(cid, topic, sid)
            elif op == OP_SCHEMA:
                sid = _U16.unpack_from(buf, body)[0]
                name, p = _string(buf, body + 2)
                _, p = _string(buf, p)
                (n,) = _U32.unpack_from(buf, p)
                out.schemas[sid] = (name, buf[p + 4 : p + 4 + n])

    report = ScanReport()
    for rec in scan(path, report):  # CRC-checked; damaged chunks are skipped, not read
        if isinstance(rec, bytes):
            walk(rec)
        elif isinstance(rec, Schema):
            out.schemas[rec.id] = (rec.name, rec.data)
        elif isinstance(rec, Channel):
            channel(rec.id, rec.topic, rec.schema_id)
        elif isinstance(rec, Message) and rec.channel_id in wanted:
            topic = wanted[rec.channel_id]
            out.times[topic].append(rec.log_time)
            out.data[topic].append(rec.data)
        elif isinstance(rec, Metadata):
            out.metadata[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Attachment):
            out.attachments[rec.name] = bytes(rec.data)
    out.complete = report.finalized and report.intact
    if not report.finalized:
        out.stopped = "; ".join(report.damage) or "no summary: the run was cut short"
    elif not report.intact:
        out.stopped = "; ".join(report.damage)
    return out


def decoder_for(messages: Messages, topic: str) -> Any:
    """mcap-ros2-support's decoder for one topic's schema (for variable-layout messages)."""
    from mcap_ros2._dynamic import generate_dynamic

    schema = messages.schema_of(topic)
    if schema is None:
        raise KeyError(topic)
    name, text = schema
    return generate_dynamic(name, text.decode())[name]
