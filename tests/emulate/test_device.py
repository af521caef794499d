"""An emulated board's output on a pty the host reads late: late frames, never cut ones."""

from __future__ import annotations

import os
import select

import numpy as np

from coopgrasp.backends.hardware import protocol as proto
from coopgrasp.emulate.device import Device


def test_a_pty_read_late_gets_every_frame_whole(tmp_path) -> None:
    """The host (the slave side) does not read while the board writes far more than the pty
    holds: a frame the pty takes only part of is finished later, so the host's decoder sees
    no CRC error (it used to see one whenever a busy host left the pty full)."""
    dev = Device(
        name="serial",
        index=0,
        link=tmp_path / "serial.tty",
        baud=1_000_000,
        scaling=None,
        sensor=None,
        faults=[],
        rng=np.random.default_rng(0),
    )
    dev.open()
    decoder = proto.FrameDecoder()
    try:
        payload = bytes(range(40))
        for k in range(4000):  # ~200 kB: many times what a pty holds
            dev.send(proto.FrameType.STATE, payload, 0)
            dev.flush(1 << 62)
            if k % 500 == 499:  # the host reads, now and then, everything there is
                while select.select([dev.slave], [], [], 0)[0]:
                    decoder.feed(os.read(dev.slave, 65536))
        for _ in range(100):  # the rest, until the board has nothing left
            dev.flush(1 << 62)
            while select.select([dev.slave], [], [], 0)[0]:
                decoder.feed(os.read(dev.slave, 65536))
            if not dev.outbox and not dev.rest:
                break
        assert decoder.crc_errors == 0 and decoder.garbage_bytes == 0
        assert decoder.frames == dev.frames_sent > 0
        # what did not fit was lost whole: the host counts it as missing frames
        assert decoder.frames + decoder.sequence_gaps == 4000
    finally:
        dev.close()
