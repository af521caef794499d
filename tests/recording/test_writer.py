"""The log writer: ROS 2 messages, metadata and attachments as the official reader sees them."""

from __future__ import annotations

import struct

import numpy as np
import zstandard
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

from coopgrasp.recording.writer import LogWriter


def test_messages_metadata_and_attachments_read_back(tmp_path) -> None:
    path = tmp_path / "w.mcap"
    w = LogWriter(path, chunk_size=1024)
    w.channel("/note", "std_msgs/String")
    for k in range(50):
        w.write("/note", {"data": f"tick {k}"}, k * 1000)
    w.metadata("coopgrasp", {"seed": "7"})
    w.attach("experiment.yaml", "application/yaml", b"name: x\n")
    w.flush()
    w.finish()
    w.finish()  # safe twice
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        got = [(m.log_time, m.sequence, d.data) for _, _, m, d in reader.iter_decoded_messages()]
        assert got == [(k * 1000, k, f"tick {k}") for k in range(50)]
        assert next(reader.iter_metadata()).metadata == {"seed": "7"}
        att = next(reader.iter_attachments())
        assert att.name == "experiment.yaml" and att.data == b"name: x\n"
        assert reader.get_header().profile == "ros2"
    assert w.messages == 50


def test_message_indexes_point_at_their_messages(tmp_path) -> None:
    path = tmp_path / "idx.mcap"
    w = LogWriter(path, chunk_size=4096)
    a = w.channel("/a", "std_msgs/String")
    b = w.channel("/b", "std_msgs/String")
    ev = w.channel("/events", "std_msgs/String")
    rng = np.random.default_rng(0)
    expected: dict[int, list[int]] = {a: [], b: [], ev: []}
    t0 = 0
    for batch in range(20):
        n = int(rng.integers(1, 60))
        t_ns = t0 + np.arange(n, dtype=np.int64) * 1000
        t0 = int(t_ns[-1]) + 1000
        payload = {cid: bytes(rng.integers(0, 255, 8 * n, dtype=np.uint8)) for cid in (a, b)}
        w.write_ticks([(a, 8, payload[a]), (b, 8, payload[b])], t_ns)
        expected[a] += t_ns.tolist()
        expected[b] += t_ns.tolist()
        w.write("/events", {"data": f"batch {batch}"}, t0)  # mcap's own add_message
        expected[ev].append(t0)
        if batch % 7 == 6:
            w.flush()
    w.finish()

    seen: dict[int, list[int]] = {a: [], b: [], ev: []}
    chunk = b""
    with open(path, "rb") as f:
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, Chunk):
                chunk = zstandard.ZstdDecompressor().decompress(
                    record.data, max_output_size=record.uncompressed_size
                )
            elif isinstance(record, MessageIndex):
                offsets = [o for _, o in record.records]
                assert offsets == sorted(offsets)
                for log_time, offset in record.records:
                    op, _length, channel, _seq, log = struct.unpack_from("<BQHIQ", chunk, offset)
                    assert op == 0x05 and channel == record.channel_id and log == log_time
                    seen[record.channel_id].append(log_time)
    assert seen == expected
