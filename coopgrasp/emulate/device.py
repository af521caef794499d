"""One emulated board: a pty linked at the driver's port, the wire's timing, the board's faults."""

from __future__ import annotations

import contextlib
import os
import struct
import time
import tty
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp.backends.hardware import convert
from coopgrasp.backends.hardware import protocol as proto
from coopgrasp.emulate.faults import EmulatorFault

#: frames that wait for room on the pty at most (about a quarter of a second of states); older
#: ones are lost whole, as a board drops what its host does not read
MAX_WAITING = 256


@dataclass
class Device:
    """One emulated board."""

    name: str
    index: int  # robot index in the physics
    link: Path  # where the pty is linked (the driver's port)
    baud: int
    scaling: convert.Scaling
    sensor: Any  # the robot's sensor model (true force -> measured force)
    faults: list[EmulatorFault]
    rng: np.random.Generator
    version: int = proto.PROTOCOL_VERSION
    watchdog_ns: int = 50_000_000
    rate_hz: int = 1000
    master: int = -1
    slave: int = -1
    pty_name: str = ""
    decoder: proto.FrameDecoder = field(default_factory=proto.FrameDecoder)
    seq: int = 0
    connected: bool = False  # a HELLO came
    enabled: bool = False  # motors on
    tripped: bool = False  # the watchdog turned the motors off
    gone: bool = False  # disconnected for good
    enabled_at_s: float | None = None  # device time of the first ENABLE (fault clock)
    enabled_at_ns: int = 0  # ... and its wall time (perf_counter_ns)
    last_command_ns: int = 0
    # COMMANDs not yet applied by a free-running device, oldest first, each with the time its
    # wire time has passed
    pending: deque[tuple[tuple[int, ...], int, int]] = field(default_factory=deque)
    ack: int = proto.NO_ACK  # sequence number of the last COMMAND applied
    answer_ns: int = 0  # when the last applied COMMAND had fully arrived: its answer's start
    next_command: tuple[int, ...] | None = None  # answered, applied at the next physics step
    sampled_step: int = -1  # the physics step of the last STATE (an answer is always newer)
    arrivals: Any = None  # (seq, perf_counter_ns read) of every COMMAND, or None: not recorded
    torque: np.ndarray = field(default_factory=lambda: np.zeros(0))
    adc_held: int | None = None  # the stuck ADC value
    outbox: list[tuple[int, bytes]] = field(default_factory=list)  # (due ns, frame)
    rest: bytes = b""  # the unwritten end of a frame the pty took only part of
    frames_sent: int = 0
    commands: int = 0
    commands_enabled: int = 0  # COMMANDs taken since the first ENABLE: the host's ticks
    period_s: float = 0.001  # control period

    def __post_init__(self) -> None:
        # the hot path's constants: a STATE frame's header and payload in one layout
        # (protocol.encode of a protocol.State, the same bytes), a COMMAND's payload layout,
        # the encoder scaling as Python floats (for two or three joints numpy's cost per call
        # is most of the work), and the wire time of each frame size met
        n = self.torque.size
        self._state_frame = struct.Struct(f"<BBHIB{n}iHBH")  # type, length, seq | State
        self._state_length = 4 + 1 + 4 * n + 5
        self._command_layout = struct.Struct(f"<BB{n}h")  # protocol.Command
        self._wire: dict[int, int] = {}
        if self.scaling is not None:
            self._zero = self.scaling.zero_rad.tolist()
            self._per_count = self.scaling.rad_per_count.tolist()
            self._full_scale = self.scaling.torque_full_scale_nm.tolist()

    def open(self) -> None:
        """Create the pty and link it at the port path (replacing only a stale link)."""
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line discipline: a byte pipe like a UART
        os.set_blocking(self.master, False)
        self.pty_name = os.ttyname(self.slave)
        if self.link.is_symlink():
            target = os.readlink(self.link)
            if os.path.exists(target):  # a live pty: another emulator's board is there
                self.close()
                raise FileExistsError(
                    f"{self.link} is linked to {target}, which is open (another `coopgrasp "
                    "emulate`?): stop that one or give this one another --port"
                )
            self.link.unlink()  # stale: its emulator is gone
        elif self.link.exists():
            raise FileExistsError(
                f"{self.link} exists and is not a link: give the emulator another port path"
            )
        self.link.parent.mkdir(parents=True, exist_ok=True)
        self.link.symlink_to(self.pty_name)

    def fault(self, kind: str, t_s: float) -> EmulatorFault | None:
        """The active fault of this kind, if any."""
        if not self.faults or self.enabled_at_s is None:
            return None
        # time since ENABLE: the host's run time, which is the wall clock's (a host that skips
        # a missed period sends no command for it; the physics lags the host when the
        # emulator falls behind)
        wall_s = (time.perf_counter_ns() - self.enabled_at_ns) * 1e-9
        rel = max(t_s - self.enabled_at_s, self.commands_enabled * self.period_s, wall_s)
        for f in self.faults:
            if f.kind == kind and f.active(rel):
                return f
        return None

    def wire_ns(self, n_bytes: int) -> int:
        """Time n_bytes take on the line (8N1)."""
        ns = self._wire.get(n_bytes)
        if ns is None:
            ns = self._wire[n_bytes] = int(proto.wire_time_s(n_bytes, self.baud) * 1e9)
        return ns

    def send(self, frame_type: int, payload: bytes, ready_ns: int) -> None:
        """Queue a frame; it leaves when its wire time from `ready_ns` has passed."""
        frame = proto.encode(frame_type, self.seq, payload)
        self.seq = (self.seq + 1) & 0xFFFF
        self.outbox.append((ready_ns + self.wire_ns(len(frame)), frame))

    def send_state(
        self, time_us: int, counts: list[int], adc: int, status: int, ready_ns: int
    ) -> None:
        """Queue a STATE frame (protocol.State(time_us, counts, adc, status, self.ack)), as
        `send` does, packed in one call."""
        body = self._state_frame.pack(
            proto.FrameType.STATE,
            self._state_length,
            self.seq,
            time_us,
            len(counts),
            *counts,
            adc,
            status,
            self.ack,
        )
        frame = proto.SYNC + body + proto.crc16(body).to_bytes(2, "little")
        self.seq = (self.seq + 1) & 0xFFFF
        self.outbox.append((ready_ns + self.wire_ns(len(frame)), frame))

    def counts(self, q_rad: np.ndarray) -> list[int]:
        """Encoder counts for joint angles (rad): convert.rad_to_counts."""
        return [
            round((a - z) / r)
            for a, z, r in zip(q_rad.tolist(), self._zero, self._per_count, strict=True)
        ]

    def command(self, payload: bytes) -> tuple[bool, tuple[int, ...]] | None:
        """A COMMAND payload for this board's joints: (enable, values), or None for one that
        is malformed or for another joint count (protocol.Command.unpack, checked)."""
        layout = self._command_layout
        if len(payload) != layout.size or payload[1] != self.torque.size:
            return None
        enable, _, *values = layout.unpack(payload)
        return bool(enable), tuple(values)

    def apply(self, values: tuple[int, ...]) -> None:
        """The torques (N*m) for per-mille commands: convert.command_to_torque, in place."""
        full = convert.COMMAND_FULL_SCALE
        self.torque[:] = [v * s / full for v, s in zip(values, self._full_scale, strict=True)]

    def flush(self, now_ns: int) -> None:
        """Write the frames that are due, whole: a pty the host has not read for a while may
        take part of a frame, and the rest goes first once there is room (a host busy elsewhere
        sees late frames, never cut ones); a pty with no room at all drops whole frames."""
        if self.gone or not (self.outbox or self.rest):
            return
        if len(self.outbox) > MAX_WAITING:  # nobody reads: the oldest are lost, whole
            del self.outbox[: len(self.outbox) - MAX_WAITING]
        if self.rest and not self._write_rest():
            return
        keep = []
        for k, (due, frame) in enumerate(self.outbox):
            if due > now_ns:
                keep.append((due, frame))
                continue
            try:
                n = os.write(self.master, frame)
            except OSError:  # full (nobody reads): the frame is lost as a whole
                continue
            self.frames_sent += 1
            if n < len(frame):  # the rest, and everything after it, waits for room
                self.rest = frame[n:]
                keep.extend(self.outbox[k + 1 :])
                break
        self.outbox = keep

    def _write_rest(self) -> bool:
        """The rest of a half-written frame; True once it is all out."""
        try:
            n = os.write(self.master, self.rest)
        except OSError:
            return False
        self.rest = self.rest[n:]
        return not self.rest

    def close(self) -> None:
        """Pull the cable: close the pty and remove the link."""
        self.gone = True
        self.outbox.clear()
        self.rest = b""
        for fd in (self.master, self.slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self.slave = -1
        with contextlib.suppress(OSError):
            # only our own link: another emulator's (after this one's went stale) stays
            if self.pty_name and os.readlink(self.link) == self.pty_name:
                self.link.unlink()
