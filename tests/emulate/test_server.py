"""The emulator's serve loop (one process, both boards) against real host drivers on ptys."""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time

import numpy as np

from coopgrasp.backends.hardware import protocol as proto
from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.emulate.server import Emulator
from tests.backends.hardware.conftest import HW

#: a slow rate: the emulator's answers and steps are far apart in time
RATE = ["rate_hz=50"]


class _Host:
    """The host side of one board's pty, frame by frame (the protocol, no driver)."""

    def __init__(self, port: str) -> None:
        self.fd = os.open(port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        self.decoder = proto.FrameDecoder()
        self.seq = 0

    def send(self, frame_type: int, payload: bytes = b"") -> int:
        seq, self.seq = self.seq, self.seq + 1
        os.write(self.fd, proto.encode(frame_type, seq, payload))
        return seq

    def receive(self, want: int, timeout_s: float = 10.0) -> list[proto.Frame]:
        """Frames until one of type `want` has come (AssertionError after timeout_s)."""
        out: list[proto.Frame] = []
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            select.select([self.fd], [], [], 0.05)
            with contextlib.suppress(BlockingIOError):
                out += self.decoder.feed(os.read(self.fd, 4096))
            if any(f.type == want for f in out):
                return out
        raise AssertionError(f"no frame of type {want:#x} within {timeout_s} s: {out}")

    def answer(self, values: tuple[int, ...]) -> proto.State:
        """COMMAND these values; the STATE that acknowledges it."""
        seq = self.send(proto.FrameType.COMMAND, proto.Command(True, values).pack())
        while True:
            for f in self.receive(proto.FrameType.STATE):
                if f.type == proto.FrameType.STATE:
                    state = proto.State.unpack(f.payload)
                    if state.ack == seq:
                        return state

    def close(self) -> None:
        os.close(self.fd)


@contextlib.contextmanager
def _serving(tmp_path, overrides: list[str]):
    registries = default_registries(plugins=False)
    exp = load_experiment(HW, registries, overrides).model
    ports = {r: str(tmp_path / f"{r}.tty") for r in exp.robots}
    emu = Emulator(exp, registries, ports=ports, watchdog_ms=5000)
    emu.open()
    stop: list[int] = []
    server = threading.Thread(target=emu.serve, kwargs={"should_stop": lambda: bool(stop)})
    server.start()
    hosts = {r: _Host(p) for r, p in ports.items()}
    try:
        yield emu, hosts
    finally:
        stop.append(1)
        server.join(10)
        for h in hosts.values():
            h.close()
        emu.close()


def test_a_board_answers_with_what_it_sampled_then_applies_the_command(tmp_path) -> None:
    """At the protocol level: each COMMAND's STATE is the state sampled as it arrived (the
    torques it carries are not in it yet; they are in the next answer), one physics period
    after the previous answer, acknowledging that command. A board that applied the command
    and stepped its physics before answering would put the torque in its own answer."""
    with _serving(tmp_path, RATE) as (emu, hosts):
        for h, d in zip(hosts.values(), emu.devices, strict=True):
            h.send(proto.FrameType.HELLO, proto.Hello(proto.PROTOCOL_VERSION, d.torque.size).pack())
            h.receive(proto.FrameType.HELLO_ACK)
            h.send(proto.FrameType.ENABLE)
        n = {r: d.torque.size for r, d in zip(hosts, emu.devices, strict=True)}
        period_us = round(1e6 / 50)
        answers: dict[str, list[proto.State]] = {r: [] for r in hosts}
        kick = 5  # commands 0..4 hold the joints at zero torque, 5.. push them
        for k in range(kick + 3):
            for r, h in hosts.items():
                value = 600 if k >= kick else 0
                answers[r].append(h.answer((value,) * n[r]))
        for r, states in answers.items():
            counts = [s.counts for s in states]
            # no torque yet: the joints rest where they are, up to the answer to the kick itself
            assert all(c == counts[0] for c in counts[: kick + 1]), (r, counts)
            # ... which the next answer shows, applied for one period
            assert counts[kick + 1] != counts[kick], (r, counts)
            times = [s.time_us for s in states]
            # one physics period between answers: the world steps once per command
            assert np.all(np.diff(times) == period_us), (r, times)


def test_a_board_answers_at_once_when_the_other_boards_command_is_late(tmp_path) -> None:
    """One world behind two boards: a board's command is answered at once even when the other
    board's never comes (the shared world steps on its next command instead), and the serve
    loop sleeps meanwhile, it does not poll the ptys in a busy loop that would take a core
    from the host's control loop."""
    with _serving(tmp_path, RATE) as (emu, hosts):
        for h, d in zip(hosts.values(), emu.devices, strict=True):
            h.send(proto.FrameType.HELLO, proto.Hello(proto.PROTOCOL_VERSION, d.torque.size).pack())
            h.receive(proto.FrameType.HELLO_ACK)
            h.send(proto.FrameType.ENABLE)
        (a, d_a), (b, d_b) = zip(hosts.values(), emu.devices, strict=True)
        a.answer((0,) * d_a.torque.size)
        b.answer((0,) * d_b.torque.size)
        wakeups = emu.wakeups
        first = a.answer((0,) * d_a.torque.size)  # the other board's command never comes
        time.sleep(0.1)  # five periods
        second = a.answer((0,) * d_a.torque.size)  # answered at once, a step later
        assert second.time_us - first.time_us == round(1e6 / 50)
        # waking for the commands and the answers' wire time: a handful, not the thousands
        # of passes of a loop that polls while it waits
        assert emu.wakeups - wakeups < 20, emu.wakeups - wakeups


def test_serving_freezes_what_was_built_out_of_the_garbage_collector(tmp_path) -> None:
    """While it serves, the emulator's objects built before (physics, models, configs) are
    frozen: a full collection of them would stall the board past the host's link timeout."""
    import gc

    registries = default_registries(plugins=False)
    exp = load_experiment(HW, registries).model
    emu = Emulator(exp, registries, robots=["parallel"], ports={"parallel": str(tmp_path / "p")})
    emu.open()
    frozen: list[int] = []
    try:
        emu.serve(should_stop=lambda: frozen.append(gc.get_freeze_count()) or len(frozen) > 2)
    finally:
        emu.close()
    assert min(frozen) > 10_000, frozen  # the whole built heap, not a few objects
    assert gc.get_freeze_count() == 0  # and given back to the collector afterwards
