"""Contract of recording/mcap_chunk.py with the installed mcap: the internals exist, and blocks
written through them read back, with the official reader, exactly as add_message writes them."""

from __future__ import annotations

import struct

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer

from coopgrasp.recording.mcap_chunk import ChunkAccess
from coopgrasp.recording.writer import LogWriter


def test_the_installed_mcap_has_the_internals_the_writer_uses(tmp_path) -> None:
    with open(tmp_path / "a.mcap", "wb") as f:
        w = Writer(f)
        w.start()
        access = ChunkAccess.of(w)
        assert access is not None, "mcap's Writer internals changed: update mcap_chunk.py"
        assert callable(access.finalize)
        assert hasattr(access.statistics, "channel_message_counts")
        w.finish()


def test_an_object_without_them_gives_none() -> None:
    assert ChunkAccess.of(object()) is None


def _read(path) -> list[tuple[str, int, int, bytes]]:
    with open(path, "rb") as f:
        return [
            (c.topic, m.log_time, m.sequence, m.data)
            for _, c, m in make_reader(f).iter_messages(log_time_order=False)
        ]


def test_write_ticks_equals_one_add_message_per_message(tmp_path) -> None:
    n = 5000  # several chunks at a small chunk size
    t_ns = np.arange(n, dtype=np.int64) * 1_000_000
    payload = [np.arange(n * 12, dtype=np.uint8).tobytes(), struct.pack("<d", 1.5) * n]
    fast, slow = tmp_path / "fast.mcap", tmp_path / "slow.mcap"
    for path, batched in ((fast, True), (slow, False)):
        w = LogWriter(path, chunk_size=4096)
        if not batched:
            w._chunk_access = None  # the public API, message by message
        a = w.channel("/a", "std_msgs/String")
        b = w.channel("/b", "std_msgs/String")
        w.write_ticks([(a, 12, payload[0]), (b, 8, payload[1])], t_ns)
        w.finish()
    assert _read(fast) == _read(slow)
    assert len(_read(fast)) == 2 * n


def test_compact_chunk_indexes_give_the_summary_mcap_writes(tmp_path) -> None:
    """The chunk indexes kept encoded (recording/mcap_chunk.CompactChunkIndexes) read back
    as the ones mcap's own list writes."""
    from coopgrasp.recording.mcap_chunk import CompactChunkIndexes, compact_chunk_indexes

    summaries = []
    for compact in (False, True):
        path = tmp_path / f"{compact}.mcap"
        with open(path, "wb") as f:
            w = Writer(f, chunk_size=1024)
            w.start()
            if compact:
                assert compact_chunk_indexes(w)
                assert isinstance(w._Writer__chunk_indices, CompactChunkIndexes)
            sid = w.register_schema("s", "jsonschema", b"{}")
            cid = w.register_channel("/a", "json", sid)
            for k in range(400):
                w.add_message(cid, k, b"x" * 40, k, k)
            w.finish()
        with open(path, "rb") as f:
            summaries.append(make_reader(f).get_summary().chunk_indexes)
    assert len(summaries[0]) > 5 and summaries[0] == summaries[1]
