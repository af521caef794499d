"""The one place that reaches into the mcap Writer's internals: its open chunk and statistics.

`write_ticks` appends whole blocks of Message records to the chunk in progress (about 1 us a
message instead of the public `add_message`'s ~3-8 us). That needs three private members of
mcap's Writer; they are read here only, checked against the installed mcap when a log is
opened (tests/recording/test_mcap_chunk.py is the contract), and pyproject pins the mcap
versions this was tested with. Without them the writer falls back to the public API.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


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
