"""What the host says about a board that misbehaves on the link: a malformed handshake, a
board that goes silent after it, a board's FAULT text, two emulators on one port."""

from __future__ import annotations

import contextlib
import os
import select
import subprocess
import threading
import time
import tty
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopgrasp.backends.hardware import protocol as proto
from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.core.errors import BuildError
from coopgrasp.emulate.server import Emulator
from tests.backends.hardware.conftest import CLI, HW, emulate
from tests.backends.hardware.test_serial_driver import make_driver

#: a board's answer to HELLO: (frame type, payload) frames, or None for silence
Answer = Callable[[proto.Frame], list[tuple[int, bytes]]]


@contextlib.contextmanager
def fake_board(tmp_path: Path, name: str, answer: Answer) -> Iterator[Path]:
    """A pty linked at tmp_path/name.tty whose board answers each frame from the host with
    `answer(frame)` (a thread in this process: a board that speaks exactly what a test says)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    link = tmp_path / f"{name}.tty"
    link.symlink_to(os.ttyname(slave))
    stop = threading.Event()

    def serve() -> None:
        decoder, seq = proto.FrameDecoder(), 0
        while not stop.is_set():
            if not select.select([master], [], [], 0.02)[0]:
                continue
            try:
                data = os.read(master, 4096)
            except OSError:
                return
            for frame in decoder.feed(data):
                for ftype, payload in answer(frame):
                    os.write(master, proto.encode(ftype, seq, payload))
                    seq += 1

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield link
    finally:
        stop.set()
        thread.join(5)
        os.close(master)
        os.close(slave)


def _ack(joints: int) -> bytes:
    return proto.HelloAck(proto.PROTOCOL_VERSION, joints, 1000, 50).pack()


@given(payload=st.binary(max_size=12).filter(lambda p: len(p) != 6))
@settings(max_examples=15, deadline=None)
def test_a_malformed_hello_ack_is_a_located_error(tmp_path_factory, payload: bytes) -> None:
    """A HELLO_ACK with a valid CRC and a payload of any other size than 6 bytes (the 1-byte
    one of the report above all) is a BuildError naming the port, not a struct.error."""
    tmp_path = tmp_path_factory.mktemp("ack")

    def answer(frame: proto.Frame) -> list[tuple[int, bytes]]:
        return [(proto.FrameType.HELLO_ACK, payload)] if frame.type == proto.FrameType.HELLO else []

    with fake_board(tmp_path, "serial", answer) as port:
        driver, _ = make_driver("serial", port)
        with pytest.raises(BuildError) as err:
            driver.open()
    assert str(port) in err.value.message and "malformed answer to HELLO" in err.value.message
    assert err.value.path[-1] == "port"


@pytest.mark.wallclock
def test_a_board_that_falls_silent_after_the_handshake_is_the_one_blamed(tmp_path) -> None:
    """The serial board shakes hands and sends nothing more; the parallel one (an emulator)
    streams its states: the stop names the serial board's port, never the healthy board."""

    def answer(frame: proto.Frame) -> list[tuple[int, bytes]]:
        return [(proto.FrameType.HELLO_ACK, _ack(3))] if frame.type == proto.FrameType.HELLO else []

    with (
        emulate(tmp_path, ["parallel"], "--watchdog-ms", "1000") as emu,
        fake_board(tmp_path, "serial", answer) as serial_port,
    ):
        out = subprocess.run(
            [*CLI, "run", str(HW), "--no-log", "-q", "--duration", "2"]
            + ["--set", f"robots.parallel.driver.port={emu.ports['parallel']}"]
            + ["--set", f"robots.serial.driver.port={serial_port}"],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert out.returncode == 1 and "Traceback" not in out.stderr, out.stderr
    stop = [line for line in out.stderr.splitlines() if line.startswith("safe stop")]
    assert stop, out.stderr
    assert str(serial_port) in stop[0] and "sends no state" in stop[0], stop
    flat = " ".join(out.stderr.split())  # (the summary's lines are wrapped)
    assert f"{emu.ports['parallel']}: no state" not in flat, out.stderr
    assert "parallel: " not in flat.split("safe stop", 1)[-1], out.stderr


@given(text=st.binary(min_size=1, max_size=80))
@settings(max_examples=30, deadline=None)
def test_a_boards_fault_text_reaches_the_terminal_without_control_characters(
    tmp_path_factory, text: bytes
) -> None:
    """Whatever bytes a FAULT frame carries (ESC sequences that retitle a terminal, erase or
    hide the `safe stop` line), the host's fault message has no control character in it, and
    printable text passes unchanged."""
    tmp_path = tmp_path_factory.mktemp("fault")

    def answer(frame: proto.Frame) -> list[tuple[int, bytes]]:
        if frame.type == proto.FrameType.HELLO:
            return [(proto.FrameType.HELLO_ACK, _ack(3))]
        return [(proto.FrameType.FAULT, b"\x1b]0;pwned\x07\x1b[2K\r" + text)]

    with fake_board(tmp_path, "serial", answer) as port:
        driver, _ = make_driver("serial", port)
        driver.open()
        try:
            driver.command(np.zeros(3))
            end = time.monotonic() + 10
            while not driver.fault and time.monotonic() < end:
                driver.wait_state(0.05)
        finally:
            driver.close()
    assert driver.fault_code == "link.device_fault", driver.fault
    assert all(c.isprintable() for c in driver.fault), repr(driver.fault)
    shown = text.decode("ascii", "replace")
    if shown.isprintable():
        assert driver.fault.endswith(shown)


def _emulator(tmp_path: Path, port: Path) -> Emulator:
    registries = default_registries(plugins=False)
    exp = load_experiment(HW, registries).model
    return Emulator(exp, registries, robots=["serial"], ports={"serial": str(port)})


def test_a_second_emulator_on_a_live_port_is_refused_and_leaves_the_first_ones_link(
    tmp_path,
) -> None:
    """A second emulator for the port of a running one refuses (naming the port) instead of
    taking the link over; the first one's link stays, and only its own exit removes it. A
    link left by an emulator that is gone (its pty closed) is replaced."""
    port = tmp_path / "serial.tty"
    first = _emulator(tmp_path, port)
    first.open()
    try:
        mine = os.readlink(port)
        second = _emulator(tmp_path, port)
        with pytest.raises(FileExistsError, match="another `coopgrasp emulate`"):
            second.open()
        second.close()
        assert os.readlink(port) == mine  # the second's exit left the first's link alone
    finally:
        first.close()
    assert not port.is_symlink()  # the first's own exit removed it
    # a stale link (its pty gone) is taken over; its old emulator's exit cannot remove ours
    os.symlink("/dev/pts/999999", port)
    third = _emulator(tmp_path, port)
    third.open()
    try:
        assert os.readlink(port) == third.devices[0].pty_name
    finally:
        third.close()
    assert not port.is_symlink()
