"""The coopgrasp serial protocol (docs/hardware-protocol.md): binary frames, CRC-16, sequence.

    frame = SYNC (0xA5 0x5A) | type u8 | length u8 | seq u16 | payload (length bytes) | crc u16

Little-endian. The CRC is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over type, length, seq
and payload. `FrameDecoder` is a streaming parser: it finds frames in any byte stream, skips
garbage, rejects (and counts) frames with a bad CRC, and reports sequence gaps.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass, field
from enum import IntEnum
from typing import NamedTuple

SYNC = b"\xa5\x5a"
PROTOCOL_VERSION = 1
HEADER = struct.Struct("<BBH")  # type, length, seq
MAX_JOINTS = 8
NO_ACK = 0xFFFF  # a STATE's ack before the device applied any COMMAND (a sequence number
# the host never sends: it numbers its frames 0 .. 0xFFFE)


class FrameType(IntEnum):
    """Frame types; host -> device below 0x80, device -> host from 0x80."""

    HELLO = 0x01  # host: protocol version, joints expected
    COMMAND = 0x02  # host: enable flag, one int16 command per joint (per mille of full scale)
    ENABLE = 0x03  # host: motors on
    DISABLE = 0x04  # host: motors off
    HELLO_ACK = 0x81  # device: protocol version, joints, state rate, watchdog
    STATE = 0x82  # device: time, encoder counts, ADC value, status flags
    FAULT = 0x83  # device: fault code


class Status(IntEnum):
    """Bits of a STATE frame's status byte."""

    ENABLED = 0x01  # motors powered
    WATCHDOG = 0x02  # the device-side watchdog tripped (no command for too long)
    ADC_FAULT = 0x04  # the force channel is out of range / disconnected
    OVERCURRENT = 0x08  # a driver limited its current


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (check value of b'123456789' is 0x29B1); binascii's C loop."""
    return binascii.crc_hqx(data, crc)


def encode(frame_type: int, seq: int, payload: bytes = b"") -> bytes:
    """One frame on the wire."""
    if len(payload) > 255:
        raise ValueError("payload longer than 255 bytes")
    body = HEADER.pack(int(frame_type), len(payload), seq & 0xFFFF) + payload
    return SYNC + body + struct.pack("<H", crc16(body))


# --- payloads -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Hello:
    """Host -> device: which protocol and how many joints the host expects."""

    version: int
    joints: int

    def pack(self) -> bytes:
        return struct.pack("<BB", self.version, self.joints)

    @classmethod
    def unpack(cls, p: bytes) -> Hello:
        return cls(*struct.unpack("<BB", p))


@dataclass(frozen=True)
class HelloAck:
    """Device -> host: what the device is."""

    version: int
    joints: int
    state_rate_hz: int
    watchdog_ms: int

    def pack(self) -> bytes:
        return struct.pack("<BBHH", self.version, self.joints, self.state_rate_hz, self.watchdog_ms)

    @classmethod
    def unpack(cls, p: bytes) -> HelloAck:
        """ValueError for a payload of another size (a device speaking something else)."""
        if len(p) != 6:
            raise ValueError(f"HELLO_ACK payload of {len(p)} bytes, not 6")
        return cls(*struct.unpack("<BBHH", p))


@dataclass(frozen=True)
class State:
    """Device -> host, streamed at the state rate."""

    time_us: int  # device clock (wraps at 2**32)
    counts: tuple[int, ...]  # encoder counts per joint
    adc: int  # force channel, raw ADC counts
    status: int  # Status bits
    ack: int = NO_ACK  # sequence number of the last COMMAND applied (NO_ACK: none yet)

    def pack(self) -> bytes:
        n = len(self.counts)
        return struct.pack(
            f"<IB{n}iHBH", self.time_us, n, *self.counts, self.adc, self.status, self.ack
        )

    @classmethod
    def unpack(cls, p: bytes) -> State:
        n = p[4]
        if n > MAX_JOINTS or len(p) != 4 + 1 + 4 * n + 5:
            raise ValueError(f"STATE payload of {len(p)} bytes does not fit {n} joints")
        values = struct.unpack(f"<IB{n}iHBH", p)
        return cls(values[0], tuple(values[2 : 2 + n]), values[2 + n], values[3 + n], values[4 + n])


@dataclass(frozen=True)
class Command:
    """Host -> device: one command per joint, per mille of the driver's full scale."""

    enable: bool
    values: tuple[int, ...]  # -1000 .. 1000

    def pack(self) -> bytes:
        n = len(self.values)
        clipped = [max(-1000, min(1000, int(v))) for v in self.values]
        return struct.pack(f"<BB{n}h", int(self.enable), n, *clipped)

    @classmethod
    def unpack(cls, p: bytes) -> Command:
        n = p[1]
        if len(p) != 2 + 2 * n:
            raise ValueError(f"COMMAND payload of {len(p)} bytes does not fit {n} joints")
        values = struct.unpack(f"<BB{n}h", p)
        return cls(bool(values[0]), tuple(values[2:]))


PAYLOADS = {
    FrameType.HELLO: Hello,
    FrameType.HELLO_ACK: HelloAck,
    FrameType.STATE: State,
    FrameType.COMMAND: Command,
}


class Frame(NamedTuple):
    """A decoded frame (a named tuple: a decoder makes one per frame, twice a tick per robot)."""

    type: int
    seq: int
    payload: bytes

    def decode(self) -> object:
        """The payload as its dataclass (raw bytes for types without one)."""
        kind = (
            PAYLOADS.get(FrameType(self.type))
            if self.type in FrameType._value2member_map_
            else None
        )
        return kind.unpack(self.payload) if kind else self.payload


@dataclass
class FrameDecoder:
    """Streaming parser with link statistics."""

    buffer: bytearray = field(default_factory=bytearray)
    crc_errors: int = 0  # frames rejected for a bad CRC
    garbage_bytes: int = 0  # bytes skipped while looking for a sync
    sequence_gaps: int = 0  # frames missing, from sequence numbers
    frames: int = 0  # good frames
    _last_seq: int | None = None

    def feed(self, data: bytes) -> list[Frame]:
        """Add bytes; return the complete, valid frames found."""
        self.buffer += data
        out = []
        buf = self.buffer
        while True:
            start = buf.find(SYNC)
            if start < 0:
                keep = 1 if buf.endswith(SYNC[:1]) else 0
                self.garbage_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.garbage_bytes += start
                del buf[:start]
            if len(buf) < 2 + HEADER.size:
                break
            ftype, length, seq = HEADER.unpack_from(buf, 2)
            total = 2 + HEADER.size + length + 2
            if len(buf) < total:
                break
            body = bytes(buf[2 : total - 2])
            if buf[total - 2] | buf[total - 1] << 8 != crc16(body):  # the CRC, little-endian
                self.crc_errors += 1
                del buf[:2]  # resynchronise after this sync
                continue
            del buf[:total]
            if self._last_seq is not None:
                gap = (seq - self._last_seq - 1) & 0xFFFF
                if 0 < gap < 0x8000:
                    self.sequence_gaps += gap
            self._last_seq = seq
            self.frames += 1
            out.append(Frame(ftype, seq, body[HEADER.size :]))
        return out


def printable(text: str) -> str:
    """A device's text made safe for a terminal and a log: control characters (ESC sequences
    that would retitle, erase or hide lines) written as escapes."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def check_handshake(ack: HelloAck, joints: int, port: str) -> None:
    """Refuse a device that speaks another protocol version or has another joint count."""
    if ack.version != PROTOCOL_VERSION:
        raise ConnectionError(
            f"{port}: the device speaks protocol version {ack.version}, coopgrasp speaks "
            f"{PROTOCOL_VERSION}: update the firmware or coopgrasp"
        )
    if ack.joints != joints:
        raise ConnectionError(
            f"{port}: the device drives {ack.joints} joints, the robot spec has {joints}"
        )


def wire_time_s(frame_bytes: int, baud: int) -> float:
    """Time a frame takes on a UART line (8N1: 10 bits a byte)."""
    return frame_bytes * 10 / baud
