"""The `serial` driver: one robot's board over the coopgrasp serial protocol (pyserial).

Every frame is checked before it is used: CRC and length (by the decoder), joint count, ADC
range, device time running forward. A rejected frame is counted and dropped, never used. A
port that fails (unplugged, closed by the device) sets `fault`, which the backend turns into a
SAFE_STOP naming the port.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp.backends.hardware import convert
from coopgrasp.backends.hardware import protocol as proto
from coopgrasp.backends.hardware.driver import DriverContext, LinkStats
from coopgrasp.config.components import SerialDriverConfig
from coopgrasp.core.errors import BuildError


class SerialDriver:
    """Host side of one serial link (see docs/hardware-protocol.md)."""

    def __init__(self, config: SerialDriverConfig, ctx: DriverContext) -> None:
        self.config = config
        self.port = config.port
        self.path = ctx.path
        self.n = ctx.n_joints
        self.scaling = convert.scaling(config, ctx.home_rad, ctx.effort_nm, ctx.path)
        self.q_rad = np.array(ctx.home_rad, float)
        self.dq_rad_s = np.zeros(self.n)
        self.force_n = math.nan
        self.status = 0
        self.received_ns = 0  # host time (perf_counter_ns) of the last good STATE
        self.command_seq: int | None = None  # sequence number of the last COMMAND sent
        self.acked = proto.NO_ACK  # the last COMMAND the device says it applied
        self.command_held_s = math.nan  # device time between the last two acknowledged commands
        self._acked_at_us: int | None = None  # device time of the state that first acked it
        self.fault = ""  # set once the link has failed: the message, naming the port
        self.fault_code = ""
        self.stats = LinkStats()
        self.low_latency = False
        self.ack: proto.HelloAck | None = None
        self._decoder = proto.FrameDecoder()
        self._seq = 0
        self._enabled = False
        self._off_confirmed = True  # the device confirmed motors off (True until an ENABLE)
        self._last_time_us: int | None = None
        self._velocity_tau_s = 1.0 / (2.0 * math.pi * config.velocity_cutoff_hz)
        self._serial: Any = None
        # the hot path's constants: convert.py's formulas on Python floats (the same IEEE
        # operations in the same order, so the same numbers; for two or three joints numpy's
        # cost per call is most of the work), and the frames' layouts compiled once
        sc = self.scaling
        self._zero = sc.zero_rad.tolist()
        self._per_count = sc.rad_per_count.tolist()
        self._full_scale = sc.torque_full_scale_nm.tolist()
        self._state_layout = struct.Struct(f"<IB{self.n}iHBH")  # protocol.State
        self._command_layout = struct.Struct(f"<BB{self.n}h")  # protocol.Command
        self._applied = np.zeros(self.n)  # the torques last commanded, as the device applies them

    # --- link ------------------------------------------------------------------------------

    def open(self) -> None:
        """Open the port and shake hands; BuildError (located at the port) if that fails."""
        import serial

        where = (*self.path, "port")
        try:
            self._serial = serial.Serial(
                self.port, self.config.baud, timeout=0, write_timeout=0, exclusive=True
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            hint = ""
            if not Path(self.port).exists():
                hint = (
                    " (no such device: is the board plugged in? `coopgrasp emulate "
                    "EXPERIMENT.yaml` puts an emulated one there)"
                )
            reason = getattr(exc, "strerror", None) or str(exc)  # getattr-ok: an OSError's
            raise BuildError(where, f"cannot open {self.port}: {reason}{hint}") from None
        if self.config.low_latency:
            # FTDI/USB adapters buffer up to 16 ms by default; a pty or CDC port has no such
            # setting, which is fine.
            try:
                self._serial.set_low_latency_mode(True)
                self.low_latency = True
            except (OSError, AttributeError, ValueError):
                self.low_latency = False
        self._serial.reset_input_buffer()
        self._send(proto.FrameType.HELLO, proto.Hello(proto.PROTOCOL_VERSION, self.n).pack())
        deadline = time.monotonic() + self.config.handshake_timeout_s
        while self.ack is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self.close()
                raise BuildError(
                    where,
                    f"{self.port}: no answer to HELLO within {self.config.handshake_timeout_s:g} s "
                    "(is the board powered, running coopgrasp firmware, at this baud rate?)",
                )
            self._wait(min(remaining, 0.05))
            for frame in self._frames():
                if frame.type == proto.FrameType.HELLO_ACK:
                    try:
                        self.ack = proto.HelloAck.unpack(frame.payload)
                    except ValueError as exc:
                        self.close()
                        raise BuildError(
                            where,
                            f"{self.port}: malformed answer to HELLO ({exc}): is this a "
                            "coopgrasp board, with firmware of this protocol version?",
                        ) from None
        try:
            proto.check_handshake(self.ack, self.n, self.port)
        except ConnectionError as exc:
            self.close()
            raise BuildError(where, str(exc)) from None

    def fileno(self) -> int:
        """The port's file descriptor, for select()."""
        return self._serial.fileno()

    def _wait(self, timeout_s: float) -> None:
        select.select([self._serial.fileno()], [], [], max(0.0, timeout_s))

    def _frames(self) -> list[proto.Frame]:
        """Whatever complete frames arrived (non-blocking); a failed port sets `fault`."""
        if self.fault:
            return []
        # the port is open non-blocking: one read() call, no select while data flows
        # (pyserial's read costs three system calls a tick)
        fd = self._serial.fd
        try:
            data = os.read(fd, 4096)
            if not data:
                # raw mode returns nothing when nothing is there; readable and still nothing
                # is a hang-up (pyserial's test for an unplugged adapter)
                if not select.select([fd], [], [], 0)[0]:
                    return []
                data = os.read(fd, 4096)
                if not data:
                    self._fail("link.disconnected", f"{self.port}: the device is gone (hang-up)")
                    return []
        except BlockingIOError:
            return []
        except OSError as exc:  # EIO: the other side of the line is gone
            self._fail("link.disconnected", f"{self.port}: the device is gone ({exc})")
            return []
        self.stats.bytes_in += len(data)
        frames = self._decoder.feed(data)
        d = self._decoder
        self.stats.crc_errors = d.crc_errors
        self.stats.sequence_gaps = d.sequence_gaps
        self.stats.garbage_bytes = d.garbage_bytes
        return frames

    def _send(self, frame_type: int, payload: bytes = b"") -> None:
        if self.fault or self._serial is None:
            return
        frame = proto.encode(frame_type, self._seq, payload)
        try:
            # non-blocking: a frame that does not fit the driver's buffer now would be late
            # anyway; its lost tail makes a CRC error at the device, and the device watchdog
            # sees the missing command
            if os.write(self._serial.fd, frame) < len(frame):
                self.stats.short_writes += 1
        except BlockingIOError:
            self.stats.short_writes += 1
        except OSError as exc:
            self._fail("link.disconnected", f"{self.port}: cannot write to the device ({exc})")
        self._seq = (self._seq + 1) % proto.NO_ACK  # 0 .. 0xFFFE: NO_ACK is never ours

    def _fail(self, code: str, message: str) -> None:
        if not self.fault:
            self.fault, self.fault_code = message, code

    # --- state in ----------------------------------------------------------------------------

    def poll(self) -> bool:
        """Take in what arrived; True if a new, valid STATE was among it."""
        fresh = False
        for frame in self._frames():
            if frame.type == proto.FrameType.STATE:
                fresh = self._take_state(frame.payload) or fresh
            elif frame.type == proto.FrameType.FAULT:
                self.stats.device_faults += 1
                text = proto.printable(frame.payload.decode("ascii", "replace")) or "unspecified"
                self._fail("link.device_fault", f"{self.port}: the device reports a fault: {text}")
        return fresh

    def _take_state(self, payload: bytes) -> bool:
        n = self.n
        # protocol.State's layout for this robot's joints; any other size or joint count is a
        # frame this robot cannot use
        if len(payload) != self._state_layout.size or payload[4] != n:
            self.stats.rejected += 1
            return False
        values = self._state_layout.unpack(payload)
        time_us, counts, adc, status = values[0], values[2 : 2 + n], values[2 + n], values[3 + n]
        s = self.scaling
        if adc > s.adc_max:
            self.stats.rejected += 1  # a well-formed frame with impossible content
            return False
        # convert.counts_to_rad
        q = [z + c * r for z, c, r in zip(self._zero, counts, self._per_count, strict=True)]
        if self._last_time_us is not None:
            dt_us = (time_us - self._last_time_us) & 0xFFFFFFFF
            if dt_us == 0 or dt_us >= 0x80000000:  # repeated or running backwards
                self.stats.rejected += 1
                return False
            dt = dt_us * 1e-6
            # first-order low-pass of the encoder differences (exact discretisation)
            blend = 1.0 - math.exp(-dt / self._velocity_tau_s)
            self.dq_rad_s[:] = [
                v + blend * ((qj - pj) / dt - v)
                for v, qj, pj in zip(self.dq_rad_s.tolist(), q, self.q_rad.tolist(), strict=True)
            ]
        self.q_rad[:] = q
        self._last_time_us = time_us
        self.status = status
        ack = values[4 + n]
        if ack != self.acked and ack != proto.NO_ACK:  # the device applied a new command
            if self._acked_at_us is not None:  # ... and held the one before for this long
                self.command_held_s = ((time_us - self._acked_at_us) & 0xFFFFFFFF) * 1e-6
            self._acked_at_us = time_us
        self.acked = ack
        self.force_n = math.nan if status & proto.Status.ADC_FAULT else convert.adc_to_force(s, adc)
        if self._enabled and status & proto.Status.WATCHDOG:
            self._fail(
                "link.device_watchdog",
                f"{self.port}: the device's watchdog turned the motors off (commands too late)",
            )
        self.received_ns = time.perf_counter_ns()
        self.stats.states += 1
        return True

    def wait_state(self, timeout_s: float) -> bool:
        """Block until a STATE arrives or timeout_s passes; True if one did."""
        deadline = time.monotonic() + timeout_s
        while not self.fault:
            if self.poll():
                return True
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._wait(min(remaining, 0.01))
        return False

    @property
    def answered(self) -> bool:
        """The latest state reflects the last command (or no command was sent yet)."""
        return self.command_seq is None or self.acked == self.command_seq

    # --- commands out ----------------------------------------------------------------------

    def command(self, tau_nm: np.ndarray) -> np.ndarray:
        """Send joint torques (N*m); returns what the device was asked for (quantised)."""
        if not self._enabled:
            self._send(proto.FrameType.ENABLE)
            self._enabled = True
            self._off_confirmed = False
        full = convert.COMMAND_FULL_SCALE
        values = []
        for tau, scale in zip(tau_nm.tolist(), self._full_scale, strict=True):
            # convert.torque_to_command: rint (half to even, as round), clipped to full scale
            v = tau / scale * full
            values.append(-full if v <= -full else full if v >= full else round(v))
        self.command_seq = self._seq
        self._send(proto.FrameType.COMMAND, self._command_layout.pack(1, self.n, *values))
        self.stats.commands += 1
        # convert.command_to_torque
        self._applied[:] = [
            v * scale / full for v, scale in zip(values, self._full_scale, strict=True)
        ]
        return self._applied  # (overwritten by the next command)

    @property
    def enabled(self) -> bool:
        """The host enabled the motors (ENABLE sent, no DISABLE since)."""
        return self._enabled

    def disable(self) -> None:
        """Send DISABLE (motors off) if the motors may be on: also after a link fault, since a
        device that still listens must stop; `motors_off` then says when the device confirms."""
        if self._serial is None or not self._enabled:
            return
        self._enabled = False
        self._off_confirmed = False
        frame = proto.encode(proto.FrameType.DISABLE, self._seq)
        self._seq = (self._seq + 1) % proto.NO_ACK
        with contextlib.suppress(OSError):  # a port that is gone: `motors_off` stays False
            os.write(self._serial.fd, frame)

    def motors_off(self) -> bool:
        """Take in what arrived (non-blocking); True once the device has confirmed the last
        DISABLE (a STATE with its ENABLED bit clear: the motors are unpowered, by DISABLE or by
        its own watchdog), or if they were never enabled."""
        if self._off_confirmed or self._serial is None:
            return self._off_confirmed
        # read even after a link fault (the normal path reads nothing once `fault` is set):
        # only the status byte of well-formed states is looked at here
        try:
            data = os.read(self._serial.fd, 4096)
        except OSError:  # nothing there (EAGAIN), or the device is gone (EIO)
            return False
        layout = self._state_layout
        for frame in self._decoder.feed(data):
            if frame.type == proto.FrameType.STATE and len(frame.payload) == layout.size:
                status = frame.payload[layout.size - 3]  # status u8, then ack u16
                if not status & proto.Status.ENABLED:
                    self._off_confirmed = True
        return self._off_confirmed

    def close(self) -> None:
        """Motors off (DISABLE, not waited for: `disable` and `motors_off` do that) and the
        port closed; safe to call twice."""
        if self._serial is None:
            return
        self.disable()
        with contextlib.suppress(Exception):  # a port that is gone closes as well as it can
            self._serial.close()
        self._serial = None
