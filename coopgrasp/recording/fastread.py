"""A fast linear MCAP message reader for our own analysis paths (report, replay).

mcap's Python reader parses each record through a byte stream object, about 20 us a message;
a 60 s log has ~850 000. This reader takes whole chunks from `recording/scan.py` (decompressed
in C, CRC-checked, damaged ones skipped), locates their message records from the message
indices that follow each chunk (vectorised with numpy, checked against the chunk: a chunk
whose index is missing or disagrees is walked record by record instead), and keeps, for the
topics asked for, where each payload lies (the chunks' bytes joined into 16 MiB blocks as they
come). Fixed-size payloads then come out as one numpy array per topic (`Messages.fixed`), with
no Python object per message: a 60 s stable_grasp log in about 0.3 s of CPU. It reads
cut-short and damaged files: every intact chunk. Raises NotMcapError for a file that is not
MCAP.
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


BLOCK_BYTES = 16 << 20  # the chunks read are joined into buffers of about this size


@dataclass
class _Block:
    """The kept messages of consecutive chunks, their bytes joined into one buffer: per message
    its payload's start and length in it, channel id and log time, in file order."""

    buffer: np.ndarray  # uint8
    starts: np.ndarray  # int64
    lengths: np.ndarray  # int64
    channels: np.ndarray  # uint16
    log_times: np.ndarray  # uint64, ns
    by_channel: dict[int, np.ndarray]  # channel id -> its rows, in file order

    @classmethod
    def join(cls, pieces: list[tuple[Any, Any, Any, Any, Any]]) -> _Block:
        """One block of (chunk bytes, payload starts, lengths, channel ids, log times) pieces."""
        bases = np.cumsum([0] + [len(piece[0]) for piece in pieces], dtype=np.int64)[:-1]

        def cat(k: int, dtype: Any) -> np.ndarray:
            return np.concatenate([np.zeros(0, dtype)] + [piece[k] for piece in pieces])

        starts = [piece[1] + base for piece, base in zip(pieces, bases.tolist(), strict=True)]
        channels = cat(3, np.uint16)
        order = np.argsort(channels, kind="stable")  # every channel's rows: one stable sort
        cids, first = np.unique(channels[order], return_index=True)
        bounds = [*first.tolist(), len(order)]
        return cls(
            np.frombuffer(b"".join(piece[0] for piece in pieces), np.uint8),
            np.concatenate([np.zeros(0, np.int64), *starts]),
            cat(2, np.int64),
            channels,
            cat(4, np.uint64),
            {int(c): order[bounds[k] : bounds[k + 1]] for k, c in enumerate(cids.tolist())},
        )

    def rows(self, cids: list[int]) -> np.ndarray:
        """The rows of these channels' messages, in file order."""
        parts = [self.by_channel[c] for c in cids if c in self.by_channel]
        if len(parts) == 1:
            return parts[0]
        return np.sort(np.concatenate([np.zeros(0, np.int64), *parts]))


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
    # (chunk bytes, payload starts in them, lengths, channel ids, log times) not yet joined
    _pending: list[tuple[Any, Any, Any, Any, Any]] = field(default_factory=list, repr=False)
    _pending_bytes: int = field(default=0, repr=False)
    _blocks: list[_Block] = field(default_factory=list, repr=False)

    def schema_of(self, topic: str) -> tuple[str, bytes] | None:
        """(schema name, schema text) of a topic."""
        for sid_topic, sid in self.channels.values():
            if sid_topic == topic:
                return self.schemas.get(sid)
        return None

    def _keep(self, piece: tuple[Any, Any, Any, Any, Any]) -> None:
        """Keep a chunk's wanted messages; join the kept chunks once they fill a block (so
        the chunks' bytes are held twice for one block at most)."""
        self._pending.append(piece)
        self._pending_bytes += len(piece[0])
        if self._pending_bytes >= BLOCK_BYTES:
            self._seal()

    def _seal(self) -> None:
        if self._pending:
            self._blocks.append(_Block.join(self._pending))
            self._pending, self._pending_bytes = [], 0

    def _parts(self, topic: str) -> list[tuple[_Block, np.ndarray]]:
        """Each block and the rows of `topic`'s messages in it, in file order."""
        self._seal()
        cids = [cid for cid, (t, _) in self.channels.items() if t == topic]
        return [(block, block.rows(cids)) for block in self._blocks]

    def count(self, topic: str) -> int:
        """How many messages of `topic` were read."""
        return sum(len(rows) for _, rows in self._parts(topic)) if topic in self.topics else 0

    def log_times(self, topic: str) -> np.ndarray:
        """The log times (ns) of a topic's messages, in file order."""
        parts = [block.log_times[rows] for block, rows in self._parts(topic)]
        return np.concatenate([np.zeros(0, np.uint64), *parts])

    def payloads(self, topic: str, limit: int | None = None) -> list[bytes]:
        """A topic's CDR payloads (the first `limit` if given), one bytes object each, in file
        order (for variable-layout messages; `fixed` is the fast path)."""
        out: list[bytes] = []
        for block, rows in self._parts(topic):
            raw, rows = block.buffer.data, rows[: None if limit is None else limit - len(out)]
            starts, lengths = block.starts[rows].tolist(), block.lengths[rows].tolist()
            out += [bytes(raw[a : a + n]) for a, n in zip(starts, lengths, strict=True)]
        return out

    def fixed(self, topic: str, size: int) -> np.ndarray:
        """The payloads of `topic` that are exactly `size` bytes, as an (n, size) uint8 array
        in file order (a message of another size, not of this layout, is left out)."""
        out = [np.zeros((0, size), np.uint8)]
        for block, rows in self._parts(topic):
            rows = rows[block.lengths[rows] == size]
            if not rows.size:
                continue
            # every `size`-byte window of the buffer as one item (a view), then the payloads'
            buf = block.buffer
            windows = np.ndarray(
                (len(buf) - size + 1,), np.dtype((np.void, size)), buf, strides=(1,)
            )
            out.append(windows[block.starts[rows]].view(np.uint8).reshape(-1, size))
        return out[-1] if len(out) == 2 else np.concatenate(out)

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
            out._keep((chunk.data, *columns))
        elif keep.any():
            out._keep((chunk.data, *(c[keep] for c in columns)))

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
            out._keep(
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
