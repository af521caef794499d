"""`coopgrasp emulate`: boards that speak the serial protocol on ptys, with physics behind them.

One emulator process serves one or more robots of a hardware experiment. Each robot is a
*device*: a pty (linked at the driver's `port`), a frame decoder, the device-side watchdog,
encoders and an ADC computed from the simulated robot and its sensor model. The physics is
the experiment's `backend.emulator` (pybullet); with only some of the robots emulated, the
object is clamped in place, since the other robots are not there to hold it.

Timing, as firmware would do it: a device is *command-synchronous* — every COMMAND is its tick:
it applies the torques, the physics advances one period, and it answers with a STATE, after
the emulated wire time of both frames. A device without commands (before ENABLE, after its
watchdog) free-runs at the state rate. `free_run=True` makes devices always free-run (the
command is applied at the next tick), to exercise an asynchronous link.

Faults (times in seconds since the device's first ENABLE, which is the host's run time):
disconnect (the pty closes, like a pulled cable), stall (the firmware hangs: nothing in or out),
drop (STATE frames lost), crc (STATE frames corrupted on the wire), stuck (the ADC repeats one
value). A fault is written `KIND[:ROBOT]@START[+DURATION][%PERCENT]`.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import select
import time
import tty
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp.backends.base import BackendSetup, BuildError, RobotSetup
from coopgrasp.backends.hardware import convert
from coopgrasp.backends.hardware import protocol as proto

FAULT_KINDS = ("disconnect", "stall", "drop", "crc", "stuck")
_FAULT = re.compile(
    r"^(?P<kind>[a-z]+)(:(?P<robot>[\w-]+))?@(?P<start>[\d.]+)"
    r"(\+(?P<duration>[\d.]+))?(%(?P<percent>[\d.]+))?$"
)


@dataclass(frozen=True)
class EmulatorFault:
    """One injected fault."""

    kind: str  # one of FAULT_KINDS
    robot: str | None  # which device (None: every device)
    start_s: float  # seconds after the device's first ENABLE
    duration_s: float = math.inf  # how long it lasts (disconnect: forever)
    fraction: float = 1.0  # drop / crc: the share of frames hit

    def active(self, t_s: float) -> bool:
        """Is the fault on at device time t_s?"""
        return self.start_s <= t_s < self.start_s + self.duration_s


def parse_fault(text: str) -> EmulatorFault:
    """`KIND[:ROBOT]@START[+DURATION][%PERCENT]`, e.g. `crc:serial@5+1%20`; ValueError if not."""
    m = _FAULT.match(text.strip())
    if m is None or m["kind"] not in FAULT_KINDS:
        raise ValueError(
            f"bad fault {text!r}: write KIND[:ROBOT]@START[+DURATION][%PERCENT] with KIND one of "
            f"{', '.join(FAULT_KINDS)}, e.g. disconnect:serial@12 or crc@5+1%20"
        )
    return EmulatorFault(
        kind=m["kind"],
        robot=m["robot"],
        start_s=float(m["start"]),
        duration_s=float(m["duration"]) if m["duration"] else math.inf,
        fraction=float(m["percent"]) / 100 if m["percent"] else 1.0,
    )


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
    last_command_ns: int = 0
    # COMMANDs not yet applied, oldest first, each with the time its wire time has passed:
    # a command-synchronous device ticks once per command, however late it reads them
    pending: deque[tuple[tuple[int, ...], int, int]] = field(default_factory=deque)
    ack: int = proto.NO_ACK  # sequence number of the last COMMAND applied
    answer_ns: int = 0  # when the last applied COMMAND had fully arrived: its answer's start
    torque: np.ndarray = field(default_factory=lambda: np.zeros(0))
    adc_held: int | None = None  # the stuck ADC value
    outbox: list[tuple[int, bytes]] = field(default_factory=list)  # (due ns, frame)
    frames_sent: int = 0
    commands: int = 0
    commands_enabled: int = 0  # COMMANDs taken since the first ENABLE: the host's ticks
    period_s: float = 0.001  # control period

    def open(self) -> None:
        """Create the pty and link it at the port path (replacing only a stale link)."""
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line discipline: a byte pipe like a UART
        os.set_blocking(self.master, False)
        self.pty_name = os.ttyname(self.slave)
        if self.link.is_symlink():
            self.link.unlink()
        elif self.link.exists():
            raise FileExistsError(
                f"{self.link} exists and is not a link: give the emulator another port path"
            )
        self.link.parent.mkdir(parents=True, exist_ok=True)
        self.link.symlink_to(self.pty_name)

    def fault(self, kind: str, t_s: float) -> EmulatorFault | None:
        """The active fault of this kind, if any."""
        if self.enabled_at_s is None:
            return None
        # time since ENABLE: the physics' or, when it lags, the host's (one command a tick)
        rel = max(t_s - self.enabled_at_s, self.commands_enabled * self.period_s)
        for f in self.faults:
            if f.kind == kind and f.active(rel):
                return f
        return None

    def wire_ns(self, n_bytes: int) -> int:
        """Time n_bytes take on the line (8N1)."""
        return int(proto.wire_time_s(n_bytes, self.baud) * 1e9)

    def send(self, frame_type: int, payload: bytes, ready_ns: int) -> None:
        """Queue a frame; it leaves when its wire time from `ready_ns` has passed."""
        frame = proto.encode(frame_type, self.seq, payload)
        self.seq = (self.seq + 1) & 0xFFFF
        self.outbox.append((ready_ns + self.wire_ns(len(frame)), frame))

    def flush(self, now_ns: int) -> None:
        """Write the frames that are due; a full pty (nobody reading) drops them, as a UART."""
        if not self.outbox or self.gone:
            return
        keep = []
        for due, frame in self.outbox:
            if due > now_ns:
                keep.append((due, frame))
                continue
            try:
                os.write(self.master, frame)
                self.frames_sent += 1
            except BlockingIOError:
                pass
            except OSError:
                pass
        self.outbox = keep

    def close(self) -> None:
        """Pull the cable: close the pty and remove the link."""
        self.gone = True
        self.outbox.clear()
        for fd in (self.master, self.slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self.slave = -1
        with contextlib.suppress(OSError):
            if self.link.is_symlink():
                self.link.unlink()


class Emulator:
    """Devices on ptys and the physics behind them."""

    def __init__(
        self,
        experiment: Any,
        registries: Any,
        robots: list[str] | None = None,
        ports: dict[str, str] | None = None,
        faults: list[EmulatorFault] | None = None,
        free_run: bool = False,
        watchdog_ms: int = 50,
        protocol_version: int = proto.PROTOCOL_VERSION,
        log: Any = None,
    ) -> None:
        from coopgrasp.pipeline.build import ComponentContext, robot_kinematics

        self.log = log or (lambda line: None)  # one line per device event (HELLO, watchdog, ...)
        exp = experiment
        backend_cfg = exp.backend
        physics_cfg = getattr(backend_cfg, "emulator", None)
        if physics_cfg is None:
            raise BuildError(
                ("backend", "type"),
                "coopgrasp emulate takes a hardware experiment (backend: {type: hardware})",
            )
        names = robots or list(exp.robots)
        unknown = [n for n in names if n not in exp.robots]
        if unknown:
            raise BuildError(
                ("robots",),
                f"no robot {', '.join(unknown)} in this experiment; "
                f"robots: {', '.join(exp.robots)}",
            )
        for f in faults or []:
            if f.robot is not None and f.robot not in names:
                raise BuildError(("robots",), f"fault {f.kind}: no emulated robot '{f.robot}'")
        self.dt_s = exp.dt_s
        self.period_ns = int(round(1e9 * self.dt_s))
        self.free_run = free_run
        seeds = np.random.SeedSequence(exp.seed).spawn(len(names))
        setups = []
        self.devices: list[Device] = []
        for index, (name, seed) in enumerate(zip(names, seeds, strict=True)):
            entry = exp.robots[name]
            path = ("robots", name)
            driver = entry.driver
            if driver is None or getattr(driver, "type", None) != "serial":
                raise BuildError((*path, "driver"), "the emulator speaks for serial drivers only")
            kin = robot_kinematics(entry, path)
            if kin is None:
                raise BuildError((*path, "spec"), "an emulated robot needs a robot spec")
            setups.append(RobotSetup(name, entry, path, None, kin))
            m = kin.robot
            scale = convert.scaling(
                driver,
                kin.home_q[kin.act].copy(),
                m.effort[m.actuated].copy(),
                (*path, "driver"),
            )
            rng_sensor, rng_faults = (np.random.default_rng(s) for s in seed.spawn(2))
            ctx = ComponentContext(name, (*path, "sensor"), self.dt_s, rng_sensor)
            self.devices.append(
                Device(
                    name=name,
                    index=index,
                    link=Path((ports or {}).get(name, driver.port)),
                    baud=driver.baud,
                    scaling=scale,
                    sensor=registries.sensor.create(entry.sensor, ctx),
                    faults=[f for f in faults or [] if f.robot in (None, name)],
                    rng=rng_faults,
                    version=protocol_version,
                    watchdog_ns=watchdog_ms * 1_000_000,
                    rate_hz=int(round(exp.rate_hz)),
                    period_s=exp.dt_s,
                    torque=np.zeros(kin.n_actuated),
                )
            )
        if len(names) < len(exp.robots):  # nobody holds the object from the other side
            physics_cfg = physics_cfg.model_copy(update={"object_fixed": True})
        self.object_fixed = physics_cfg.object_fixed
        self.world = registries.backend.create(
            physics_cfg, BackendSetup(exp, setups, self.dt_s, registries)
        )
        self.world.reset()
        for d in self.devices:
            d.sensor.reset()
        self.sim_t = 0.0
        self.steps = 0
        self._next_free_ns = 0

    # --- lifecycle -------------------------------------------------------------------------

    def open(self) -> None:
        """Create every device's pty."""
        for d in self.devices:
            d.open()

    def close(self) -> None:
        """Close every pty and the physics."""
        for d in self.devices:
            if not d.gone:
                d.close()
        self.world.close()

    @property
    def alive(self) -> bool:
        """Some device is still plugged in."""
        return any(not d.gone for d in self.devices)

    # --- the device side of the protocol ---------------------------------------------------

    def _receive(self, d: Device, now_ns: int) -> None:
        if d.gone or d.master < 0:
            return
        if d.fault("stall", self.sim_t):
            return  # a hung firmware reads nothing; bytes pile up in the pty
        try:
            data = os.read(d.master, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: no host has the pty open
            return
        for frame in d.decoder.feed(data):
            self._handle(d, frame, now_ns)

    def _handle(self, d: Device, frame: proto.Frame, now_ns: int) -> None:
        ft = frame.type
        arrived = now_ns + d.wire_ns(len(frame.payload) + 8)
        if ft == proto.FrameType.HELLO:
            d.connected, d.enabled, d.tripped = True, False, False
            d.pending.clear()
            d.ack = proto.NO_ACK
            self.log(f"{d.name}: HELLO from the host")
            ack = proto.HelloAck(d.version, d.torque.size, d.rate_hz, d.watchdog_ns // 1_000_000)
            d.send(proto.FrameType.HELLO_ACK, ack.pack(), arrived)
        elif ft == proto.FrameType.ENABLE:
            d.enabled, d.tripped, d.last_command_ns = True, False, now_ns
            if d.enabled_at_s is None:
                d.enabled_at_s = self.sim_t
        elif ft == proto.FrameType.DISABLE:
            d.enabled = False
            d.pending.clear()
            d.torque[:] = 0.0
        elif ft == proto.FrameType.COMMAND:
            try:
                cmd = proto.Command.unpack(frame.payload)
            except (ValueError, IndexError):
                return
            if len(cmd.values) != d.torque.size:
                return
            d.last_command_ns = now_ns
            d.commands += 1
            if d.enabled_at_s is not None:
                d.commands_enabled += 1
            if d.enabled and not d.tripped and cmd.enable:
                if self.free_run:  # the latest command wins at the next tick
                    d.pending.clear()
                # usable at once: the physics may run while the bytes arrive, since the answer
                # leaves only after the command's wire time (answer_ns) plus its own
                d.pending.append((cmd.values, arrived, frame.seq))

    def _watchdog(self, d: Device, now_ns: int) -> None:
        if d.enabled and not d.tripped and now_ns - d.last_command_ns > d.watchdog_ns:
            d.tripped = True  # motors off until the host enables them again
            d.pending.clear()
            d.torque[:] = 0.0
            self.log(
                f"{d.name}: watchdog: no command for {d.watchdog_ns // 1_000_000} ms "
                f"at t = {self.sim_t:.3f} s, motors off"
            )

    def _state(self, d: Device, now_ns: int) -> None:
        """Sample the encoders and the ADC; send a STATE (unless a fault eats it)."""
        if d.gone or not d.connected or d.fault("stall", self.sim_t):
            return
        r = self.world.read(d.index)
        measured = d.sensor.read(self.sim_t, r.force_true_n)
        adc = convert.force_to_adc(d.scaling, measured)
        if d.fault("stuck", self.sim_t):
            if d.adc_held is None:
                d.adc_held = adc
            adc = d.adc_held
        else:
            d.adc_held = None
        status = (proto.Status.ENABLED if d.enabled and not d.tripped else 0) | (
            proto.Status.WATCHDOG if d.tripped else 0
        )
        counts = tuple(convert.rad_to_counts(d.scaling, r.q_rad))
        time_us = int(round(self.sim_t * 1e6)) & 0xFFFFFFFF
        payload = proto.State(time_us, counts, adc, int(status), d.ack).pack()
        drop = d.fault("drop", self.sim_t)
        if drop and d.rng.random() < drop.fraction:
            d.seq = (d.seq + 1) & 0xFFFF  # the frame was sent and lost: the host sees a gap
            return
        d.send(proto.FrameType.STATE, payload, now_ns)
        crc = d.fault("crc", self.sim_t)
        if crc and d.rng.random() < crc.fraction:
            due, frame = d.outbox[-1]
            bad = bytearray(frame)
            bad[7] ^= 0x5A  # a flipped byte in the payload: the CRC no longer matches
            d.outbox[-1] = (due, bytes(bad))

    def _step(self, now_ns: int) -> None:
        """One tick of the physics with every device's newest torques, then the states.

        A device that fell behind (several commands usable at once: the emulator did not get
        the CPU) applies the newest and drops the older ones, as firmware that reads its latest
        command does; the physics then lags the host by the ticks dropped, but the fault clock
        (`Device.fault`) counts commands, so faults land at the host's times."""
        newest_applied = [False] * len(self.devices)
        for d in self.devices:
            newest = None
            newest_applied[d.index] = bool(d.pending)
            while d.pending:
                newest, d.answer_ns, d.ack = d.pending.popleft()
            if newest is not None and d.enabled and not d.tripped:
                d.torque[:] = convert.command_to_torque(d.scaling, newest)
            if not d.enabled or d.tripped or d.gone:
                d.torque[:] = 0.0
            self.world.command(d.index, d.torque)
        self.world.step()
        self.steps += 1
        self.sim_t = self.steps * self.dt_s
        for d in self.devices:
            if d.fault("disconnect", self.sim_t) and not d.gone:
                d.close()
                self.log(f"{d.name}: disconnected at t = {self.sim_t:.3f} s (fault)")
                continue
            # the answer to a command starts when the command has arrived, not when the
            # emulator is done (a board samples at once; the physics is the emulator's cost)
            self._state(d, d.answer_ns if newest_applied[d.index] else now_ns)

    def _due(self, now_ns: int) -> bool:
        """Is it time for a tick? Command-synchronous devices tick on their commands."""
        if now_ns >= self._next_free_ns and (self.free_run or not self._synced()):
            return True
        if self.free_run:
            return False
        driven = [d for d in self.devices if d.enabled and not d.tripped and not d.gone]
        driven = [d for d in driven if not d.fault("stall", self.sim_t)]
        if not driven:
            return False
        ready = [bool(d.pending) for d in driven]
        if all(ready):
            return True
        # one link late: do not hold the world for it longer than a period
        waiting = [d.pending[0][1] for d in driven if d.pending]
        return bool(waiting) and now_ns - min(waiting) > self.period_ns

    def _synced(self) -> bool:
        """Some device is being commanded (the host is the clock)."""
        return any(
            d.enabled and not d.tripped and not d.gone and not d.fault("stall", self.sim_t)
            for d in self.devices
        )

    def serve(self, duration_s: float = math.inf, should_stop: Any = None) -> None:
        """Run until duration_s of wall time, `should_stop()`, or every device is gone."""
        end_ns = time.perf_counter_ns() + (
            int(duration_s * 1e9) if math.isfinite(duration_s) else 1 << 62
        )
        self._next_free_ns = time.perf_counter_ns() + self.period_ns
        while self.alive:
            now = time.perf_counter_ns()
            if now >= end_ns or (should_stop is not None and should_stop()):
                return
            for d in self.devices:
                self._receive(d, now)
                self._watchdog(d, now)
            now = time.perf_counter_ns()
            if self._due(now):
                self._step(now)
                if now >= self._next_free_ns:
                    self._next_free_ns += self.period_ns
                    if self._next_free_ns < now:  # fell behind: do not try to catch up
                        self._next_free_ns = now + self.period_ns
                else:
                    self._next_free_ns = now + self.period_ns
            now = time.perf_counter_ns()
            for d in self.devices:
                d.flush(now)
            self._sleep(now)

    def _sleep(self, now_ns: int) -> None:
        # commanded devices wake on their commands (and on the watchdog's horizon), free-running
        # ones on their clock
        if self.free_run or not self._synced():
            wake = self._next_free_ns
        else:
            wake = now_ns + min(d.watchdog_ns for d in self.devices) // 4
        for d in self.devices:
            if d.outbox:
                wake = min(wake, min(due for due, _ in d.outbox))
            if d.pending:
                wake = now_ns  # a command to apply
        timeout = max(0.0, (wake - now_ns) * 1e-9)
        fds = [d.master for d in self.devices if not d.gone and d.master >= 0]
        if fds:
            select.select(fds, [], [], min(timeout, 0.05))
        else:
            time.sleep(min(timeout, 0.05))
