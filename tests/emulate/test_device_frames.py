"""An emulated board's frames: the hot path's one-call packing equals the protocol module's."""

from __future__ import annotations

import numpy as np

from coopgrasp.backends.hardware import convert
from coopgrasp.backends.hardware import protocol as proto
from coopgrasp.config.components import SerialDriverConfig
from coopgrasp.emulate.device import Device


def test_a_board_packs_states_and_reads_commands_as_the_protocol_does(tmp_path) -> None:
    """The board's one-call STATE frame, COMMAND unpacking and torque conversion give the
    protocol module's bytes and convert.py's numbers exactly (random frames, 2 and 3 joints)."""
    rng = np.random.default_rng(3)
    for n in (2, 3):
        cfg = SerialDriverConfig(type="serial", port="/x", counts_per_rev=4000, gear_ratio=[19] * n)
        sc = convert.scaling(cfg, rng.normal(size=n), np.abs(rng.normal(size=n)) + 0.5)
        dev = Device(
            name="b",
            index=0,
            link=tmp_path / "b.tty",
            baud=2_000_000,
            scaling=sc,
            sensor=None,
            faults=[],
            rng=rng,
            torque=np.zeros(n),
        )
        for k in range(2000):
            q = rng.normal(size=n) * 3.0
            counts = dev.counts(q)
            assert counts == convert.rad_to_counts(sc, q)
            time_us, adc = int(rng.integers(0, 2**32)), int(rng.integers(0, 1024))
            status, dev.ack, dev.seq = int(rng.integers(0, 16)), k % 0xFFFF, k * 7 % 0x10000
            seq = dev.seq
            dev.send_state(time_us, counts, adc, status, 5)
            state = proto.State(time_us, tuple(counts), adc, status, dev.ack).pack()
            frame = proto.encode(proto.FrameType.STATE, seq, state)
            assert dev.outbox.pop() == (5 + dev.wire_ns(len(frame)), frame)
            assert dev.wire_ns(len(frame)) == int(proto.wire_time_s(len(frame), 2_000_000) * 1e9)
            values = tuple(int(v) for v in rng.integers(-1000, 1001, n))
            payload = proto.Command(bool(k % 2), values).pack()
            cmd = proto.Command.unpack(payload)
            assert dev.command(payload) == (cmd.enable, cmd.values)
            dev.apply(values)
            assert np.array_equal(dev.torque, convert.command_to_torque(sc, values))
        assert dev.command(proto.Command(True, (1,) * (n + 1)).pack()) is None  # other joints
        assert dev.command(b"\x01") is None and dev.command(b"") is None
