"""A fast linear MCAP message reader for our own analysis paths (report, replay).

mcap's Python reader parses each record through a byte stream object, about 20 us a message;
a 60 s log has ~850 000. This reader takes whole chunks from `recording/scan.py` (decompressed
in C, CRC-checked, damaged ones skipped), locates their message records from the message
indices that follow each chunk (vectorised with numpy, checked against the chunk: a chunk
whose index is missing or disagrees is walked record by record instead), and keeps, for the
topics asked for, where each payload lies. Fixed-size payloads then come out as one numpy
array per topic (`Messages.fixed`), with no Python object per message. It reads cut-short and
damaged files: every intact chunk. Raises NotMcapError for a file that is not MCAP.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp.recording.scan import (
    Attachment,
    Channel,
    IndexedChunk,
    Message,
    Metadata,
    NotMcapError,
    ScanReport,
    Schema,
    scan,
)

__all__ = ["Messages", "NotMcapError", "decoder_for", "read_messages"]


@dataclass
class _Payloads:
    """Where the kept messages' payloads are: one buffer, per message its start, length,
    channel id and log time, in file order."""

    buffer: np.ndarray  # uint8
    starts: np.ndarray  # int64
    lengths: np.ndarray  # int64
    channels: np.ndarray  # uint16
    log_times: np.ndarray  # uint64, ns


@dataclass
class Messages:
    """Everything read: schemas, channels, messages per topic, metadata, attachments."""

    schemas: dict[int, tuple[str, bytes]] = field(default_factory=dict)  # id -> (name, text)
    channels: dict[int, tuple[str, int]] = field(default_factory=dict)  # id -> (topic, schema)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    complete: bool = True  # False: the file ended in a damaged or truncated record
    stopped: str = ""  # why reading stopped early
    topics: list[str] = field(default_factory=list)  # the topics read, as their channels came
    # (chunk bytes, payload starts in them, lengths, channel ids, log times) per chunk read
    _pieces: list[tuple[Any, Any, Any, Any, Any]] = field(default_factory=list, repr=False)
    _payloads: _Payloads | None = field(default=None, repr=False)
    _by_channel: dict[int, np.ndarray] | None = field(default=None, repr=False)

    def schema_of(self, topic: str) -> tuple[str, bytes] | None:
        """(schema name, schema text) of a topic."""
        for sid_topic, sid in self.channels.values():
            if sid_topic == topic:
                return self.schemas.get(sid)
        return None

    def _all(self) -> _Payloads:
        """The kept payloads in one buffer (built once, after reading)."""
        if self._payloads is None:
            pieces, self._pieces = self._pieces, []
            bases = np.cumsum([0] + [len(piece[0]) for piece in pieces], dtype=np.int64)[:-1]

            def cat(k: int, dtype: Any) -> np.ndarray:
                return np.concatenate([np.zeros(0, dtype)] + [piece[k] for piece in pieces])

            starts = [piece[1] + base for piece, base in zip(pieces, bases.tolist(), strict=True)]
            self._payloads = _Payloads(
                np.frombuffer(b"".join(piece[0] for piece in pieces), np.uint8),
                np.concatenate([np.zeros(0, np.int64), *starts]),
                cat(2, np.int64),
                cat(3, np.uint16),
                cat(4, np.uint64),
            )
        return self._payloads

    def _rows(self, topic: str) -> tuple[_Payloads, np.ndarray]:
        """The kept payloads and the row numbers of `topic`'s messages in them, file order."""
        p = self._all()
        if self._by_channel is None:  # every channel's rows at once: one stable sort
            order = np.argsort(p.channels, kind="stable")
            cids, first = np.unique(p.channels[order], return_index=True)
            bounds = [*first.tolist(), len(order)]
            self._by_channel = {
                int(c): order[bounds[k] : bounds[k + 1]] for k, c in enumerate(cids.tolist())
            }
        parts = [
            self._by_channel[cid]
            for cid, (t, _) in self.channels.items()
            if t == topic and cid in self._by_channel
        ]
        if len(parts) == 1:
            return p, parts[0]
        return p, np.sort(np.concatenate([np.zeros(0, np.int64), *parts]))

    def count(self, topic: str) -> int:
        """How many messages of `topic` were read."""
        return len(self._rows(topic)[1]) if topic in self.topics else 0

    def log_times(self, topic: str) -> np.ndarray:
        """The log times (ns) of a topic's messages, in file order."""
        p, rows = self._rows(topic)
        return p.log_times[rows]

    def payloads(self, topic: str, limit: int | None = None) -> list[bytes]:
        """A topic's CDR payloads (the first `limit` if given), one bytes object each, in file
        order (for variable-layout messages; `fixed` is the fast path)."""
        p, rows = self._rows(topic)
        raw = p.buffer.data
        starts, lengths = p.starts[rows][:limit].tolist(), p.lengths[rows][:limit].tolist()
        return [bytes(raw[a : a + n]) for a, n in zip(starts, lengths, strict=True)]

    def fixed(self, topic: str, size: int) -> np.ndarray:
        """The payloads of `topic` that are exactly `size` bytes, as an (n, size) uint8 array
        in file order (a message of another size, not of this layout, is left out)."""
        p, rows = self._rows(topic)
        rows = rows[p.lengths[rows] == size]
        if not rows.size or len(p.buffer) < size:
            return np.zeros((0, size), np.uint8)
        # every `size`-byte window of the buffer as one item (a view), then the payloads' ones
        windows = np.ndarray(
            (len(p.buffer) - size + 1,), np.dtype((np.void, size)), p.buffer, strides=(1,)
        )
        return windows[p.starts[rows]].view(np.uint8).reshape(-1, size)

    @property
    def data(self) -> dict[str, list[bytes]]:
        """topic -> its CDR payloads (a bytes object per message: slow for big logs)."""
        return {t: self.payloads(t) for t in self.topics}


def read_messages(path: str | Path, topics: set[str] | None = None) -> Messages:
    """Every message of `topics` (all if None), in file order, with its log time."""
    out = Messages()
    wanted: set[int] = set()
    keeps = np.zeros(1 << 16, bool)  # channel id -> wanted, for a chunk's ids at once

    def channel(cid: int, topic: str, schema_id: int) -> None:
        out.channels[cid] = (topic, schema_id)
        if topics is None or topic in topics:
            wanted.add(cid)
            keeps[cid] = True
            if topic not in out.topics:
                out.topics.append(topic)

    def take(chunk: IndexedChunk) -> None:
        for rec in chunk.definitions():  # CRC-checked with the chunk, before its messages
            if isinstance(rec, Channel):
                channel(rec.id, rec.topic, rec.schema_id)
            else:
                out.schemas[rec.id] = (rec.name, rec.data)
        keep = keeps[chunk.channels]
        columns = (chunk.starts, chunk.lengths, chunk.channels, chunk.log_times)
        if keep.all():  # every topic read (no copies)
            out._pieces.append((chunk.data, *columns))
        elif keep.any():
            out._pieces.append((chunk.data, *(c[keep] for c in columns)))

    report = ScanReport()
    for rec in scan(path, report, indexed=True):  # CRC-checked; damaged chunks are skipped
        if isinstance(rec, IndexedChunk):
            take(rec)
        elif isinstance(rec, Schema):
            out.schemas[rec.id] = (rec.name, rec.data)
        elif isinstance(rec, Channel):
            channel(rec.id, rec.topic, rec.schema_id)
        elif isinstance(rec, Message) and rec.channel_id in wanted:
            n = len(rec.data)
            out._pieces.append(
                (
                    rec.data,
                    np.zeros(1, np.int64),
                    np.full(1, n, np.int64),
                    np.full(1, rec.channel_id, np.uint16),
                    np.full(1, rec.log_time, np.uint64),
                )
            )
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
