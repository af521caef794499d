"""The serial protocol: round trips, CRC, resynchronisation, sequence gaps, the handshake."""

from __future__ import annotations

import random

import pytest

from coopgrasp.backends.hardware.protocol import (
    PROTOCOL_VERSION,
    Command,
    FrameDecoder,
    FrameType,
    Hello,
    HelloAck,
    State,
    check_handshake,
    crc16,
    encode,
    wire_time_s,
)

SAMPLES = [
    (FrameType.HELLO, Hello(PROTOCOL_VERSION, 3)),
    (FrameType.HELLO_ACK, HelloAck(PROTOCOL_VERSION, 2, 1000, 50)),
    (FrameType.STATE, State(123456789, (0, -2000, 2**31 - 1), 1023, 0x05)),
    (FrameType.STATE, State(7, (1, 2), 3, 0x01, ack=0x1234)),
    (FrameType.COMMAND, Command(True, (1000, -1000, 0))),
]


def test_crc_is_ccitt_false() -> None:
    assert crc16(b"123456789") == 0x29B1


@pytest.mark.parametrize(("ftype", "payload"), SAMPLES)
def test_every_frame_type_round_trips(ftype, payload) -> None:
    dec = FrameDecoder()
    (frame,) = dec.feed(encode(ftype, 7, payload.pack()))
    assert frame.type == ftype and frame.seq == 7
    assert frame.decode() == payload
    assert encode(FrameType.ENABLE, 1) and dec.feed(encode(FrameType.ENABLE, 8))[0].payload == b""


def test_corrupted_frames_are_counted_and_never_returned() -> None:
    good = [encode(FrameType.STATE, i, State(i, (i, -i), 512, 1).pack()) for i in range(50)]
    rng = random.Random(1)
    stream = bytearray()
    corrupted = set()
    for i, f in enumerate(good):
        f = bytearray(f)
        if i % 7 == 3:
            f[rng.randrange(6, len(f))] ^= 0x40  # one flipped bit in the payload or CRC
            corrupted.add(i)
        stream += f
        if i % 11 == 5:
            stream += b"\x00\xa5\x13garbage"
    dec = FrameDecoder()
    frames = []
    for k in range(0, len(stream), 5):  # bytes arrive in small pieces, as from a UART
        frames += dec.feed(bytes(stream[k : k + 5]))
    assert [f.seq for f in frames] == [i for i in range(50) if i not in corrupted]
    assert dec.crc_errors == len(corrupted)
    assert dec.sequence_gaps == len(corrupted)
    assert all(f.decode().counts == (f.seq, -f.seq) for f in frames)


def test_sequence_numbers_wrap() -> None:
    dec = FrameDecoder()
    dec.feed(encode(FrameType.STATE, 0xFFFF, State(0, (1,), 0, 0).pack()))
    dec.feed(encode(FrameType.STATE, 0x0000, State(0, (1,), 0, 0).pack()))
    assert dec.sequence_gaps == 0
    dec.feed(encode(FrameType.STATE, 0x0003, State(0, (1,), 0, 0).pack()))
    assert dec.sequence_gaps == 2


def test_handshake_refuses_another_version_or_joint_count() -> None:
    check_handshake(HelloAck(PROTOCOL_VERSION, 3, 1000, 50), 3, "/dev/ttyACM0")
    with pytest.raises(ConnectionError, match="/dev/ttyACM0: the device speaks protocol version 9"):
        check_handshake(HelloAck(9, 3, 1000, 50), 3, "/dev/ttyACM0")
    with pytest.raises(ConnectionError, match="drives 2 joints, the robot spec has 3"):
        check_handshake(HelloAck(PROTOCOL_VERSION, 2, 1000, 50), 3, "/dev/ttyACM0")


def test_wire_time_fits_a_1khz_loop_only_at_megabaud() -> None:
    n = len(encode(FrameType.STATE, 0, State(0, (0, 0, 0), 0, 0).pack()))
    assert n == 30
    assert wire_time_s(n, 115_200) > 0.002  # 2.3 ms: too slow for 1 kHz
    assert wire_time_s(n, 1_000_000) <= 0.0003  # 0.30 ms at 1 Mbaud


def test_malformed_payloads_are_rejected() -> None:
    with pytest.raises(ValueError):
        State.unpack(b"\x00\x00\x00\x00\x03\x00")
    with pytest.raises(ValueError):
        Command.unpack(b"\x01\x05\x00")
