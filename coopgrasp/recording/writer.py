"""MCAP writer for ROS 2 (CDR) messages: schemas, channels, metadata and attachments."""

from __future__ import annotations

from pathlib import Path
from typing import Any, BinaryIO

from mcap.well_known import SchemaEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic

from coopgrasp import __version__
from coopgrasp.recording.ros2msg import schema_name, schema_text

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


class LogWriter:
    """Writes ROS 2 messages (given as dicts) to an MCAP file with profile `ros2`."""

    def __init__(
        self, path: Path, *, chunk_size: int = 128 * 1024, compression: str = "zstd"
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in finish()
        self._mcap = McapWriter(
            self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression]
        )
        self._mcap.start(profile="ros2", library=f"coopgrasp {__version__}")
        self._schemas: dict[str, tuple[int, Any]] = {}
        self._channels: dict[str, tuple[int, Any]] = {}
        self._seq: dict[int, int] = {}
        self.messages = 0
        self.finished = False

    def channel(self, topic: str, msg_type: str) -> int:
        """Register (once) a topic of a message type like 'geometry_msgs/PointStamped'."""
        if topic in self._channels:
            return self._channels[topic][0]
        if msg_type not in self._schemas:
            name = schema_name(msg_type)
            text = schema_text(msg_type)
            sid = self._mcap.register_schema(name, SchemaEncoding.ROS2, text.encode())
            self._schemas[msg_type] = (sid, serialize_dynamic(name, text)[name])
        sid, encoder = self._schemas[msg_type]
        cid = self._mcap.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
        self._channels[topic] = (cid, encoder)
        self._seq[cid] = 0
        return cid

    def write(self, topic: str, message: dict, t_ns: int) -> None:
        """Encode (mcap-ros2-support) and write one message at log time `t_ns` (ns)."""
        self.write_cdr(self._channels[topic][0], self._channels[topic][1](message), t_ns)

    def write_cdr(self, channel_id: int, data: bytes, t_ns: int) -> None:
        """Write one already CDR-encoded message at log time `t_ns` (ns)."""
        seq = self._seq[channel_id]
        self._mcap.add_message(
            channel_id=channel_id, log_time=t_ns, publish_time=t_ns, sequence=seq, data=data
        )
        self._seq[channel_id] = seq + 1
        self.messages += 1

    def metadata(self, name: str, data: dict[str, str]) -> None:
        """Add a metadata record."""
        self._mcap.add_metadata(name, data)

    def attach(self, name: str, media_type: str, data: bytes, t_ns: int = 0) -> None:
        """Add an attachment (e.g. the resolved experiment YAML, a URDF)."""
        self._mcap.add_attachment(
            create_time=t_ns, log_time=t_ns, name=name, media_type=media_type, data=data
        )

    def flush(self) -> None:
        """Close the chunk in progress and push everything to the OS (survives a SIGKILL)."""
        self._mcap.flush()

    def finish(self) -> None:
        """Write the summary and footer and close the file; safe to call twice."""
        if not self.finished:
            self.finished = True
            try:
                self._mcap.finish()
            finally:
                self._file.close()

    def abandon(self) -> None:
        """After a write error: try to finish, and close the file whatever happens."""
        try:
            self.finish()
        except Exception:  # the file keeps every record flushed before the error
            if not self._file.closed:
                self._file.close()
