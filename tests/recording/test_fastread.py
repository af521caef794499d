"""The fast reader: chunks located from their message indices (vectorised) read exactly what the
record-by-record walk and the official mcap reader read, on clean, damaged and index-less files;
an index that disagrees with its chunk is never trusted."""

from __future__ import annotations

import io
import random
import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import IndexType, Writer

from coopgrasp.recording import scan as scan_module
from coopgrasp.recording.fastread import read_messages
from coopgrasp.recording.scan import IndexedChunk, Message, _by_index, iter_chunk, scan
from tests.conftest import logged_run

OP_MESSAGE_INDEX = 0x07


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    """2 s of ideal_grasp: a dozen chunks, every per-tick topic."""
    return logged_run(
        "ideal_grasp.yaml", tmp_path_factory.mktemp("log") / "ideal.mcap", "duration_s=2"
    )


def walked(path: Path) -> list[tuple[int, int, bytes]]:
    """(channel, log time, payload) of every message, the chunks walked record by record."""
    out = []
    for item in scan(path):
        if isinstance(item, bytes):
            out += [
                (r.channel_id, r.log_time, r.data) for r in iter_chunk(item) if type(r) is Message
            ]
        elif isinstance(item, Message):
            out.append((item.channel_id, item.log_time, item.data))
    return out


def indexed(path: Path) -> list[tuple[int, int, bytes]]:
    """The same from the indexed scan."""
    out = []
    for item in scan(path, indexed=True):
        if isinstance(item, IndexedChunk):
            for cid, t, a, n in zip(
                item.channels.tolist(),
                item.log_times.tolist(),
                item.starts.tolist(),
                item.lengths.tolist(),
                strict=True,
            ):
                out.append((cid, t, bytes(item.data[a : a + n])))
        elif isinstance(item, Message):
            out.append((item.channel_id, item.log_time, item.data))
    return out


@pytest.fixture
def index_uses(monkeypatch) -> list[bool]:
    """Records, per chunk, whether its message index was used (True) or it was walked."""
    uses: list[bool] = []

    def counted(data, indices):
        found = _by_index(data, indices)
        uses.append(found is not None)
        return found

    monkeypatch.setattr(scan_module, "_by_index", counted)
    return uses


def test_the_indexed_scan_reads_what_the_walk_reads(log, index_uses) -> None:
    reference = walked(log)
    assert len(reference) > 10_000
    assert indexed(log) == reference
    assert index_uses and all(index_uses)  # every chunk came from its index, none walked


def test_read_messages_equals_the_official_reader_topic_by_topic(log) -> None:
    msgs = read_messages(log)
    official: dict[str, list[tuple[int, bytes]]] = {}
    with open(log, "rb") as f:
        for _, channel, m in make_reader(f).iter_messages(log_time_order=False):
            official.setdefault(channel.topic, []).append((m.log_time, bytes(m.data)))
    assert set(official) <= set(msgs.topics)
    for topic, expected in official.items():
        payloads = msgs.payloads(topic)
        assert msgs.count(topic) == len(expected), topic
        assert payloads == [d for _, d in expected], topic
        assert msgs.log_times(topic).tolist() == [t for t, _ in expected], topic
        size = len(payloads[0])
        same = [p for p in payloads if len(p) == size]
        assert msgs.fixed(topic, size).tobytes() == b"".join(same), topic
    # a topic subset keeps only those topics
    only = read_messages(log, {"/events", "/tf"})
    assert only.topics == [t for t in msgs.topics if t in ("/events", "/tf")]
    assert only.payloads("/events") == msgs.payloads("/events")


def _index_records(blob: bytes) -> list[tuple[int, int]]:
    """(start, end) of every top-level Message Index record's content."""
    pos, out = 8, []
    while pos + 9 <= len(blob):
        op, length = struct.unpack_from("<BQ", blob, pos)
        if op == 0x02:  # footer
            break
        if op == OP_MESSAGE_INDEX:
            out.append((pos + 9, pos + 9 + length))
        pos += 9 + length
    return out


@pytest.mark.parametrize("seed", range(6))
def test_a_damaged_index_is_not_trusted(log, tmp_path, seed, index_uses) -> None:
    """Flipped bits in the message indices (outside the chunks' CRC): offsets, log times and
    channel ids that disagree with the chunk make it walked, and the messages stay the same."""
    blob = bytearray(log.read_bytes())
    rng = random.Random(seed)
    records = _index_records(bytes(blob))
    assert len(records) > 20
    for start, end in rng.sample(records, 5):
        pos = rng.randrange(start, end)
        if pos >= start + 6:  # an entry (log time, offset), not the record's own framing
            blob[pos] ^= 1 << rng.randrange(8)
        else:
            blob[start] ^= 1 << rng.randrange(8)  # the channel id
    path = tmp_path / "bad-index.mcap"
    path.write_bytes(bytes(blob))
    reference = walked(path)
    index_uses.clear()
    assert indexed(path) == reference
    assert not all(index_uses)  # the damage was seen
    assert reference == walked(log)  # chunks intact: nothing lost


def _index(pairs: list[tuple[int, int, int]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(offsets, log times, channel ids) of (channel, log time, offset) entries."""
    cids, times, offsets = (np.asarray(v) for v in zip(*pairs, strict=True))
    return offsets.astype(np.uint64), times.astype(np.uint64), cids.astype(np.uint16)


def test_an_index_that_misses_a_message_is_not_trusted() -> None:
    def message(cid: int, t: int, data: bytes) -> bytes:
        return struct.pack("<BQHIQQ", 0x05, 22 + len(data), cid, 0, t, t) + data

    topic = b"/x"
    channel = struct.pack("<BQHHI", 0x04, 4 + 4 + len(topic) + 4 + 3 + 4, 1, 0, len(topic))
    channel += topic + struct.pack("<I", 3) + b"cdr" + struct.pack("<I", 0)
    a, b = message(1, 10, b"\x00\x01\x00\x00ab"), message(1, 20, b"\x00\x01\x00\x00cd")
    chunk = channel + a + b
    at_a, at_b = len(channel), len(channel) + len(a)
    found = _by_index(chunk, _index([(1, 10, at_a), (1, 20, at_b)]))
    assert found is not None and found.others == [(0, len(channel))]
    assert found.starts.tolist() == [at_a + 31, at_b + 31]
    assert [chunk[s : s + n] for s, n in zip(found.starts, found.lengths, strict=True)] == [
        a[31:],
        b[31:],
    ]
    assert _by_index(chunk, _index([(1, 10, at_a)])) is None  # b is not in the index
    assert _by_index(chunk, _index([(1, 20, at_a), (1, 10, at_b)])) is None  # log times
    assert _by_index(chunk, _index([(2, 10, at_a), (2, 20, at_b)])) is None  # channel
    assert _by_index(chunk, _index([(1, 10, at_a), (1, 20, at_b + 1)])) is None  # inside b
    assert _by_index(chunk, _index([(1, 10, at_a), (1, 10, at_a)])) is None  # twice
    assert _by_index(chunk + b"\x00", _index([(1, 10, at_a), (1, 20, at_b)])) is None  # a tail


def test_a_log_without_message_indices_is_walked(tmp_path) -> None:
    path = tmp_path / "plain.mcap"
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=200, index_types=IndexType.CHUNK)
        w.start("ros2", "test")
        sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        cid = w.register_channel("/s", "cdr", sid)
        for k in range(50):
            w.add_message(cid, log_time=k, publish_time=k, data=b"\x00\x01\x00\x00" + bytes([k]))
        w.finish()
    msgs = read_messages(path)
    assert msgs.count("/s") == 50
    assert msgs.payloads("/s") == [b"\x00\x01\x00\x00" + bytes([k]) for k in range(50)]
    with open(path, "rb") as f:
        assert len(list(make_reader(io.BytesIO(f.read())).iter_messages())) == 50


def test_a_log_with_no_message_reads_empty(log, tmp_path) -> None:
    path = tmp_path / "magic.mcap"
    path.write_bytes(log.read_bytes()[:8])  # the magic only: a run killed at once
    msgs = read_messages(path)
    assert not msgs.complete and msgs.topics == []
    assert msgs.count("/events") == 0 and msgs.payloads("/events") == []
    assert msgs.fixed("/events", 8).shape == (0, 8) and msgs.data == {}


def test_many_blocks_read_as_one(log, monkeypatch) -> None:
    """The chunks are joined block by block as they are read (memory: one block held twice at
    most); topics spread over many blocks read the same as from one."""
    from coopgrasp.recording import fastread

    one = read_messages(log)
    monkeypatch.setattr(fastread, "BLOCK_BYTES", 20_000)  # about one chunk a block
    many = read_messages(log)
    for topic in one.topics:
        assert many.count(topic) == one.count(topic), topic
        assert many.payloads(topic) == one.payloads(topic), topic
        assert many.payloads(topic, limit=3) == one.payloads(topic)[:3], topic
        assert np.array_equal(many.log_times(topic), one.log_times(topic)), topic
        if not one.count(topic):
            continue
        size = len(one.payloads(topic, limit=1)[0])
        assert np.array_equal(many.fixed(topic, size), one.fixed(topic, size)), topic
    assert len(many._blocks) > 10 and len(one._blocks) == 1
