"""`coopgrasp emulate`: boards that speak the serial protocol on ptys, with physics behind them.

One emulator process serves one or more robots of a hardware experiment. Each robot is a
*device*: a pty (linked at the driver's `port`), a frame decoder, the device-side watchdog,
encoders and an ADC computed from the simulated robot and its sensor model. The physics is
the experiment's `backend.emulator` (pybullet); with only some of the robots emulated, the
object is clamped in place, since the other robots are not there to hold it.

Timing, as firmware would do it: a device is *command-synchronous* — every COMMAND is its tick:
it answers at once with a STATE of what it sampled as the command arrived (after the emulated
wire time of both frames), and only then applies the torques and lets the physics advance one
period. The host's critical path is its own work and the wire, as with a real board; the
physics' cost is the emulator's own (a real board's motors move while the host computes). A
device without commands (before ENABLE, after its watchdog) free-runs at the state rate.
`free_run=True` makes devices always free-run (the command is applied at the next tick, the
state sampled after it), to exercise an asynchronous link.

Faults (times in seconds since the device's first ENABLE, which is the host's run time: the
wall clock's):
disconnect (the pty closes, like a pulled cable), stall (the firmware hangs: nothing in or out),
drop (STATE frames lost), crc (STATE frames corrupted on the wire), stuck (the ADC repeats one
value). A fault is written `KIND[:ROBOT]@START[+DURATION][%PERCENT]`.
"""

from __future__ import annotations

import math
import os
import select
import sys
import time
from array import array
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp.backends.hardware import convert
from coopgrasp.backends.hardware import protocol as proto
from coopgrasp.config.components import HardwareBackendConfig, SerialDriverConfig
from coopgrasp.core.errors import BuildError
from coopgrasp.core.setup import BackendSetup, ComponentContext, RobotSetup, component_rng
from coopgrasp.emulate.device import Device
from coopgrasp.emulate.faults import EmulatorFault
from coopgrasp.pipeline.build import robot_kinematics_all
from coopgrasp.pipeline.tuning import wall_clock_tuning

#: Linux's CLOCK_REALTIME_COARSE (5, not in the time module), the clock a file's mtime is
#: stamped from; elsewhere the realtime clock
_REALTIME_COARSE = 5 if sys.platform.startswith("linux") else time.CLOCK_REALTIME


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
        record_commands: bool = False,
    ) -> None:
        self.log = log or (lambda line: None)  # one line per device event (HELLO, watchdog, ...)
        exp = experiment
        backend_cfg = exp.backend
        if not isinstance(backend_cfg, HardwareBackendConfig):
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
        physics_cfg = backend_cfg.emulator
        self.dt_s = exp.dt_s
        self.period_ns = int(round(1e9 * self.dt_s))
        self.free_run = free_run
        setups = []
        self.devices: list[Device] = []
        # every home as the run solves it (by IK clear of the scene and the robots before it)
        kins = robot_kinematics_all(exp)
        for index, name in enumerate(names):
            entry = exp.robots[name]
            path = ("robots", name)
            driver = entry.driver
            if not isinstance(driver, SerialDriverConfig):
                raise BuildError((*path, "driver"), "the emulator speaks for serial drivers only")
            kin = kins[name]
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
            # the board's sensor draws the noise the simulated run of this robot draws
            rng_sensor = component_rng(exp.seed, name, "sensor")
            rng_faults = component_rng(exp.seed, name, "emulator.faults")
            ctx = ComponentContext(name, (*path, "sensor"), self.dt_s, rng_sensor)
            self.devices.append(
                Device(
                    name=name,
                    index=index,
                    link=Path((ports or {}).get(name, driver.port)),
                    baud=driver.baud,
                    scaling=scale,
                    sensor=registries.sensor.create(entry.sensor, ctx, at=(*path, "sensor")),
                    faults=[f for f in faults or [] if f.robot in (None, name)],
                    rng=rng_faults,
                    version=protocol_version,
                    watchdog_ns=watchdog_ms * 1_000_000,
                    rate_hz=int(round(exp.rate_hz)),
                    period_s=exp.dt_s,
                    torque=np.zeros(kin.n_actuated),
                    arrivals=array("q") if record_commands else None,
                )
            )
        if len(names) < len(exp.robots):  # nobody holds the object from the other side
            physics_cfg = physics_cfg.model_copy(update={"object_fixed": True})
        self.object_fixed = physics_cfg.object_fixed
        self.world = registries.backend.create(
            physics_cfg,
            BackendSetup(exp, setups, self.dt_s, registries),
            at=("backend", "emulator"),
        )
        self.world.reset()
        for d in self.devices:
            d.sensor.reset()
        self.sim_t = 0.0
        self.steps = 0
        self.wakeups = 0  # passes of the serve loop (each after a select or a sleep)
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
            d.next_command = None
            d.ack = proto.NO_ACK
            self.log(f"{d.name}: HELLO from the host")
            ack = proto.HelloAck(d.version, d.torque.size, d.rate_hz, d.watchdog_ns // 1_000_000)
            d.send(proto.FrameType.HELLO_ACK, ack.pack(), arrived)
        elif ft == proto.FrameType.ENABLE:
            d.enabled, d.tripped, d.last_command_ns = True, False, now_ns
            if d.enabled_at_s is None:
                d.enabled_at_s, d.enabled_at_ns = self.sim_t, now_ns
        elif ft == proto.FrameType.DISABLE:
            was = "on" if d.enabled and not d.tripped else "already off"
            d.enabled = False
            d.pending.clear()
            d.next_command = None
            d.torque[:] = 0.0
            # the realtime clock a file's mtime is stamped from (coarse): a test orders this
            # against the host's log finalisation by it
            stamp = time.clock_gettime_ns(_REALTIME_COARSE)
            self.log(
                f"{d.name}: DISABLE from the host at t = {self.sim_t:.3f} s, motors off "
                f"(they were {was}; realtime {stamp} ns)"
            )
        elif ft == proto.FrameType.COMMAND:
            cmd = d.command(frame.payload)
            if cmd is None:  # malformed, or for another number of joints
                return
            enable, values = cmd
            d.last_command_ns = now_ns
            d.commands += 1
            if d.arrivals is not None:
                d.arrivals.extend((frame.seq, now_ns))
            if d.enabled_at_s is not None:
                d.commands_enabled += 1
            if not (d.enabled and not d.tripped and enable):
                return
            if self.free_run:  # the latest command wins at the next tick
                d.pending.clear()
                d.pending.append((values, arrived, frame.seq))
                return
            # a board answers at once with what it samples now, then applies the command: the
            # answer must be newer than this board's last one (the world steps first if it has
            # not moved since: a command not yet applied, or the free-running state before)
            if d.next_command is not None or d.sampled_step >= self.steps:
                self._step(now_ns)
                if d.gone:
                    return
            d.ack = frame.seq
            self._state(d, arrived)
            d.next_command = values

    def _watchdog(self, d: Device, now_ns: int) -> None:
        if d.enabled and not d.tripped and now_ns - d.last_command_ns > d.watchdog_ns:
            d.tripped = True  # motors off until the host enables them again
            d.pending.clear()
            d.next_command = None
            d.torque[:] = 0.0
            self.log(
                f"{d.name}: watchdog: no command for {d.watchdog_ns // 1_000_000} ms "
                f"at t = {self.sim_t:.3f} s, motors off"
            )

    def _state(self, d: Device, now_ns: int) -> None:
        """Sample the encoders and the ADC; send a STATE (unless a fault eats it)."""
        if d.gone or not d.connected or d.fault("stall", self.sim_t):
            return
        d.sampled_step = self.steps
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
        counts = d.counts(r.q_rad)  # convert.rad_to_counts
        time_us = int(round(self.sim_t * 1e6)) & 0xFFFFFFFF
        drop = d.fault("drop", self.sim_t)
        if drop and d.rng.random() < drop.fraction:
            d.seq = (d.seq + 1) & 0xFFFF  # the frame was sent and lost: the host sees a gap
            return
        d.send_state(time_us, counts, adc, int(status), now_ns)  # a protocol.State
        crc = d.fault("crc", self.sim_t)
        if crc and d.rng.random() < crc.fraction:
            due, frame = d.outbox[-1]
            bad = bytearray(frame)
            bad[7] ^= 0x5A  # a flipped byte in the payload: the CRC no longer matches
            d.outbox[-1] = (due, bytes(bad))

    def _step(self, now_ns: int) -> None:
        """One tick of the physics with every device's newest torques, then the states of the
        devices that tick on their own clock (command-synchronous ones answered their commands
        as they arrived, before this step).

        Free-running devices (`free_run`) that fell behind (several commands usable at once:
        the emulator did not get the CPU) apply the newest and drop the older ones, as firmware
        that reads its latest command does; the fault clock (`Device.fault`) counts commands,
        so faults land at the host's times."""
        applied = [False] * len(self.devices)
        for d in self.devices:
            newest = None
            if self.free_run:
                applied[d.index] = bool(d.pending)
                while d.pending:
                    newest, d.answer_ns, d.ack = d.pending.popleft()
            else:
                newest, d.next_command = d.next_command, None
            if newest is not None and d.enabled and not d.tripped:
                d.apply(newest)  # convert.command_to_torque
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
            if self.free_run:
                # the answer to a command starts when the command has arrived, not when the
                # emulator is done
                self._state(d, d.answer_ns if applied[d.index] else now_ns)
            elif not self._driven(d):  # a board that is not commanded streams its states
                self._state(d, now_ns)

    def _driven(self, d: Device) -> bool:
        """The host commands this device (it ticks on the host's commands)."""
        return d.enabled and not d.tripped and not d.gone and not d.fault("stall", self.sim_t)

    def _due(self, now_ns: int) -> bool:
        """Is it time for a tick? Command-synchronous devices tick on their commands: once
        each driven device has one to apply and its answer is on the wire (the physics is off
        the host's critical path). A board whose command is late does not hold the others'
        answers (they went out at once); its next command steps the world first."""
        if now_ns >= self._next_free_ns and (self.free_run or not self._synced()):
            return True
        if self.free_run:
            return False
        driven = [d for d in self.devices if self._driven(d)]
        return bool(driven) and all(d.next_command is not None and not d.outbox for d in driven)

    def _synced(self) -> bool:
        """Some device is being commanded (the host is the clock)."""
        return any(self._driven(d) for d in self.devices)

    def serve(self, duration_s: float = math.inf, should_stop: Any = None) -> None:
        """Run until duration_s of wall time, `should_stop()`, or every device is gone."""
        # a board answers in real time, as the host's loop does: what was built is frozen out
        # of the garbage collector (a full collection of the physics' and configs' objects
        # takes 15 ms here, several times that on a busy machine: past the 50 ms link timeout)
        with wall_clock_tuning(True):
            self._serve(duration_s, should_stop)

    def _serve(self, duration_s: float, should_stop: Any) -> None:
        end_ns = time.perf_counter_ns() + (
            int(duration_s * 1e9) if math.isfinite(duration_s) else 1 << 62
        )
        self._next_free_ns = time.perf_counter_ns() + self.period_ns
        readable: set[int] | None = None  # the ptys with bytes waiting (None: look at all)
        while self.alive:
            self.wakeups += 1
            now = time.perf_counter_ns()
            if now >= end_ns or (should_stop is not None and should_stop()):
                return
            for d in self.devices:
                if readable is None or d.master in readable:
                    self._receive(d, now)
                self._watchdog(d, now)
            now = time.perf_counter_ns()
            for d in self.devices:  # the answers first: the physics is the emulator's own cost
                d.flush(now)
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
            readable = self._sleep(now)

    def _sleep(self, now_ns: int) -> set[int] | None:
        """Wait for the next thing to do; the ptys that have bytes to read (None: unknown)."""
        # commanded devices wake on their commands (and on the watchdog's horizon), free-running
        # ones on their clock
        if self.free_run or not self._synced():
            wake = self._next_free_ns
        else:
            wake = now_ns + min(d.watchdog_ns for d in self.devices) // 4
        for d in self.devices:
            if d.outbox:
                wake = min(wake, min(due for due, _ in d.outbox))
        timeout = max(0.0, (wake - now_ns) * 1e-9)
        fds = [d.master for d in self.devices if not d.gone and d.master >= 0]
        if fds:
            return set(select.select(fds, [], [], min(timeout, 0.05))[0])
        time.sleep(min(timeout, 0.05))
        return None
