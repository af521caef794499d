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

import math
import os
import select
import time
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
            cmd = d.command(frame.payload)
            if cmd is None:  # malformed, or for another number of joints
                return
            enable, values = cmd
            d.last_command_ns = now_ns
            d.commands += 1
            if d.enabled_at_s is not None:
                d.commands_enabled += 1
            if d.enabled and not d.tripped and enable:
                if self.free_run:  # the latest command wins at the next tick
                    d.pending.clear()
                # usable at once: the physics may run while the bytes arrive, since the answer
                # leaves only after the command's wire time (answer_ns) plus its own
                d.pending.append((values, arrived, frame.seq))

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
            if d.pending:
                # a command waiting for the other boards' (the shared world steps on all of
                # them): until theirs arrive (their ptys wake the select) or the late-link
                # horizon of `_due`, not at once, which would spin a core the loop needs
                wake = min(wake, d.pending[0][1] + self.period_ns + 1)
        timeout = max(0.0, (wake - now_ns) * 1e-9)
        fds = [d.master for d in self.devices if not d.gone and d.master >= 0]
        if fds:
            return set(select.select(fds, [], [], min(timeout, 0.05))[0])
        time.sleep(min(timeout, 0.05))
        return None
