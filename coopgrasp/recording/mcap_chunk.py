"""The one place that reaches into the mcap Writer's internals: its open chunk and statistics.

`write_ticks` appends whole blocks of Message records to the chunk in progress (about 1 us a
message instead of the public `add_message`'s ~3-8 us). That needs three private members of
mcap's Writer; they are read here only, checked against the installed mcap when a log is
opened (tests/recording/test_mcap_chunk.py is the contract), and pyproject pins the mcap
versions this was tested with. Without them the writer falls back to the public API.

A fourth, its list of chunk indexes (the summary's, written at the end), is replaced by
`CompactChunkIndexes`: the records encoded as each chunk closes, about 150 bytes a chunk
instead of a ~2 kB Python object (a 10-minute log has 7000 chunks: 14 MB of the writer's).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mcap.data_stream import RecordBuilder


@dataclass(frozen=True)
class ChunkAccess:
    """The open chunk, the statistics and the finaliser of one mcap Writer."""

    chunk: Any  # mcap.writer's chunk builder: record_writer, message_indices, counts, times
    statistics: Any  # mcap.records.Statistics being accumulated
    finalize: Any  # closes the chunk once it is full

    @classmethod
    def of(cls, writer: Any) -> ChunkAccess | None:
        """The internals of a started mcap Writer, or None where this mcap lacks them."""
        try:
            chunk = writer._Writer__chunk_builder
            stats = writer._Writer__statistics
            finalize = writer._Writer__maybe_finalize_chunk
        except AttributeError:
            return None
        needed = ("record_writer", "message_indices", "count", "num_messages")
        if chunk is None or not all(name in dir(chunk) for name in needed):
            return None
        return cls(chunk, stats, finalize)


class CompactChunkIndexes:
    """The mcap Writer's chunk indexes as their encoded records, back to back (it only appends
    them, and at the end iterates them to `write` each into the summary)."""

    def __init__(self, existing: Any = ()) -> None:
        self._raw = bytearray()
        self._n = 0
        for index in existing:
            self.append(index)

    def append(self, index: Any) -> None:
        builder = RecordBuilder()
        index.write(builder)
        self._raw += builder.end()
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def __iter__(self):
        if self._n:
            yield _Encoded(bytes(self._raw))


@dataclass(frozen=True)
class _Encoded:
    """Records already encoded: `write` appends them to the summary as they are."""

    data: bytes

    def write(self, stream: Any) -> None:
        stream.write(self.data)


def compact_chunk_indexes(writer: Any) -> bool:
    """Keep a started mcap Writer's chunk indexes encoded (False where this mcap lacks the
    list: it then keeps its own)."""
    try:
        indexes = writer._Writer__chunk_indices
    except AttributeError:
        return False
    if not isinstance(indexes, list):
        return isinstance(indexes, CompactChunkIndexes)
    writer._Writer__chunk_indices = CompactChunkIndexes(indexes)
    return True
