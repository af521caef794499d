"""The log writer: ROS 2 messages, metadata and attachments as the official reader sees them."""

from __future__ import annotations

from mcap.reader import make_reader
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
