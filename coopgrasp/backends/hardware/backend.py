"""The hardware backend: the Backend protocol over one driver per robot, on the wall clock.

Each tick the loop's first `read` takes in what the devices sent, waiting at most
`reply_wait_fraction` of a period for a fresh state (a device that answers every command
answers within a wire round trip); `step` sends the torques. The end-effector position is
forward kinematics of the measured joints. Nothing here knows the true force: the force is the
robot's own sensor, calibrated by its driver.
"""

from __future__ import annotations

import contextlib
import math
import select
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from coopgrasp.backends.hardware.driver import DriverContext
from coopgrasp.config.components import HardwareBackendConfig
from coopgrasp.core.commands import CommandKind
from coopgrasp.core.errors import BuildError
from coopgrasp.core.protocols import Driver
from coopgrasp.core.records import EventRecord, RobotReading
from coopgrasp.core.setup import BackendSetup

#: the object's position on hardware: nobody measures it
_UNKNOWN_POSITION = np.full(3, math.nan)
_UNKNOWN_POSITION.flags.writeable = False


def _ee_position(kin: Any, native: bool) -> Callable[[np.ndarray, np.ndarray], None]:
    """fk(q_act, out): the end-effector frame's world position (m) at the measured actuated
    joints, written into `out`: in one compiled call (closure solve and forward kinematics,
    coopgrasp/native/tf.py) where the native path runs, else Pinocchio through `kin.fk`."""
    if native:
        from coopgrasp import native as native_mod

        if native_mod.available():
            from coopgrasp.native.tf import NativeTf
            from coopgrasp.native.tree import Unsupported

            try:  # the end effector relative to the model's root frame (0, the identity)
                tf = NativeTf(kin, [(0, kin.robot.ee_frame)])
            except Unsupported:
                tf = None
            if tf is not None:
                batch, buf, q0, pairs = native_mod.core().tf_batch, tf.struct.buf, tf.q0, tf.pairs
                pose = np.zeros(7)
                base_p, base_R = kin.base_p, kin.base_R
                local = pose[:3]

                def fk_native(q_act: np.ndarray, out: np.ndarray) -> None:
                    batch(buf, q0, q_act, pairs, pose)
                    np.matmul(base_R, local, out=out)
                    out += base_p

                return fk_native

    def fk_python(q_act: np.ndarray, out: np.ndarray) -> None:
        out[:] = kin.fk(q_act)

    return fk_python


class HardwareBackend:
    """Real robots (or `coopgrasp emulate`) behind their drivers."""

    command_kind = CommandKind.JOINT_TORQUE

    def __init__(self, config: HardwareBackendConfig, setup: BackendSetup) -> None:
        self.config = config
        self.dt_s = setup.dt_s
        self.connected = setup.connect
        self.wait_s = config.reply_wait_fraction * setup.dt_s
        self.drivers: list[Driver] = []
        self.readings: list[RobotReading] = []
        self.kinematics = []
        self.fk: list[Callable[[np.ndarray, np.ndarray], None]] = []  # per robot: q -> ee
        self.tips: list[np.ndarray] = []  # fingertip centre -> its leading point (world, m)
        self.torque: list[np.ndarray] = []
        self.events: list[EventRecord] = []  # link reports, drained by the loop
        self._reported: list[int] = []
        self.names: list[str] = []
        self._next_report = 0.0
        self._due = False
        self._seen_ack: list[int] = []  # per robot: the last acknowledgement looked at
        self._late: list[int] = []  # per robot: commands in a row its device held too long
        self._t_s = 0.0
        try:
            for r in setup.robots:
                self._add(r, setup)
        except BaseException:
            self.close()
            raise

    def _add(self, r, setup: BackendSetup) -> None:
        kin = r.kinematics
        if kin is None:
            raise BuildError(
                (*r.path, "spec"), "the hardware backend needs a robot spec (spec: robot.yaml)"
            )
        if r.entry.driver is None:
            raise BuildError(
                (*r.path, "driver"),
                "the hardware backend needs a driver for every robot, e.g. "
                "driver: {type: serial, port: /dev/ttyACM0}",
            )
        m = kin.robot
        ctx = DriverContext(
            robot=r.name,
            path=(*r.path, "driver"),
            n_joints=kin.n_actuated,
            home_rad=kin.home_q[kin.act].copy(),
            effort_nm=m.effort[m.actuated].copy(),
            dt_s=setup.dt_s,
        )
        driver = setup.registries.driver.create(r.entry.driver, ctx)
        self.drivers.append(driver)  # before open: close() releases it if open fails
        if setup.connect:
            driver.open()
        n = kin.n_actuated
        reading = RobotReading.empty(n)
        reading.force_true_n = math.nan  # nobody knows the true force of a real contact
        self.readings.append(reading)
        self.kinematics.append(kin)
        self.fk.append(_ee_position(kin, setup.native))
        self.tips.append(m.spec.tip_radius_m * np.asarray(r.entry.approach_axis, float))
        self.torque.append(np.zeros(n))
        self._reported.append(0)
        self._seen_ack.append(-1)
        self._late.append(0)
        self.names.append(r.name)

    # --- the Backend protocol ----------------------------------------------------------------

    def reset(self) -> None:
        """Wait for every device's first state (the robots stay where they are)."""
        # every device at once: waiting on one after another would leave the first ones'
        # states as old as the wait, and blame a healthy board for a silent one
        drivers = list(self.drivers) if self.connected else []
        waiting = [d for d in drivers if not d.fault]
        deadline = time.monotonic() + max(1.0, 20 * self.dt_s)
        while waiting and (remaining := deadline - time.monotonic()) > 0:
            select.select([d.fileno() for d in waiting], [], [], min(remaining, 0.01))
            for d in drivers:
                d.poll()
            waiting = [d for d in waiting if not d.received_ns and not d.fault]
        for d in waiting:
            d.fault = f"{d.port}: the device sends no state after the handshake"
            d.fault_code = "link.silent"
        for d in drivers:  # the others' latest states
            d.poll()
        for t in self.torque:
            t[:] = 0.0
        self._refresh(time.perf_counter_ns())

    def _take_in(self) -> None:
        """Read what arrived; wait a little for devices that have not answered yet."""
        now = time.perf_counter_ns()
        for d in self.drivers:
            d.poll()
        # wait for the answer to the last command: a state that acknowledges it
        pending = [d for d in self.drivers if not d.answered and not d.fault]
        deadline = now + int(self.wait_s * 1e9)
        while pending:
            remaining = (deadline - time.perf_counter_ns()) * 1e-9
            if remaining <= 0:
                break
            select.select([d.fileno() for d in pending], [], [], remaining)
            for d in pending:
                d.poll()
            pending = [d for d in pending if not d.answered and not d.fault]
        self._refresh(time.perf_counter_ns())

    def _refresh(self, now_ns: int) -> None:
        late_s = 1.5 * self.dt_s
        for i, d in enumerate(self.drivers):
            if d.acked != self._seen_ack[i]:  # a new command applied: how long the last one was
                self._seen_ack[i] = d.acked
                held = d.command_held_s
                self._late[i] = self._late[i] + 1 if held > late_s else 0
        for d, rd, fk, tip, tau in zip(
            self.drivers, self.readings, self.fk, self.tips, self.torque, strict=True
        ):
            rd.q_rad[:] = d.q_rad
            rd.dq_rad_s[:] = d.dq_rad_s
            rd.tau_nm[:] = tau
            fk(d.q_rad, rd.ee_position_m)
            rd.ee_position_m += tip
            rd.force_n = d.force_n
            age = (now_ns - d.received_ns) * 1e-9 if d.received_ns else math.inf
            # fresh: the answer to the last command; the supervisor HOLDs on older states
            fresh = d.answered
            rd.age_s = 0.0 if fresh else age
            if d.fault:
                rd.fault, rd.fault_code = d.fault, d.fault_code
            elif age > self.config.link_timeout_s:
                rd.fault_code = "link.stale"
                rd.fault = (
                    f"{d.port}: no state from the device for {age * 1e3:.0f} ms "
                    f"(link_timeout_s {self.config.link_timeout_s:g})"
                )

    def read(self, index: int) -> RobotReading:
        """The reading of robot `index` (the first read of a tick takes in the devices' data)."""
        if self._due:
            self._due = False
            self._take_in()
        return self.readings[index]

    def command(self, index: int, cmd: np.ndarray) -> None:
        """Actuated joint torques (N*m) for the next step."""
        self.torque[index][:] = cmd

    def step(self) -> None:
        """Send every robot its torques; the next tick's first read takes in the answers."""
        for d, tau in zip(self.drivers, self.torque, strict=True):
            tau[:] = d.command(tau)
        self._due = True
        self._t_s += self.dt_s
        if self._t_s >= self._next_report:
            self._next_report = self._t_s + self.config.link_report_period_s
            self._report()

    def _report(self) -> None:
        """One warning event per robot whose link errors grew since the last report."""
        for i, d in enumerate(self.drivers):
            errors = d.stats.errors
            if errors > self._reported[i]:
                self._reported[i] = errors
                self.events.append(
                    EventRecord(
                        self._t_s,
                        "link.errors",
                        1,
                        {
                            "robot": self.names[i],
                            "port": d.port,
                            "message": f"{d.port}: frames dropped (CRC {d.stats.crc_errors}, "
                            f"rejected {d.stats.rejected}, missing {d.stats.sequence_gaps})",
                            **{k: str(v) for k, v in d.stats.as_dict().items()},
                        },
                    )
                )

    def late_commands(self) -> int:
        """Commands in a row that some device applied for longer than 1.5 periods by its own
        clock. On real boards that is the loop's own lateness (their clocks are real time); a
        command-synchronous emulated board's physics waits for the next command (its clock
        advances one period per command), so a late host does not make it late."""
        return max(self._late, default=0)

    def sensor_range_n(self, index: int) -> float:
        """The force the robot's ADC full scale stands for (N)."""
        return self.drivers[index].scaling.force_range_n

    def drain_link_events(self) -> list[EventRecord]:
        """The link reports since the last call."""
        out, self.events = self.events, []
        return out

    def link_stats(self) -> list[dict[str, int | str]]:
        """Per robot: port and link counters."""
        return [{"port": d.port, **d.stats.as_dict()} for d in self.drivers]

    def object_position(self) -> np.ndarray:
        """Unknown on hardware: NaN (one read-only array, not a new one a tick)."""
        return _UNKNOWN_POSITION

    def disable_motors(self, timeout_s: float) -> list[EventRecord]:
        """Every robot's motors off: DISABLE to every device at once, then up to `timeout_s`
        (wall s) for each to confirm; one event per robot whose motors had been on (or whose
        device was commanded): `motors.off` (confirmed) or `motors.unconfirmed` (an error)."""
        t0 = time.perf_counter()
        was_on = [d.enabled for d in self.drivers]
        for d in self.drivers:
            d.disable()
        pending = [d for d, on in zip(self.drivers, was_on, strict=True) if on]
        deadline = t0 + timeout_s
        confirmed: dict[int, float] = {}
        while pending:
            for d in pending:
                if d.motors_off():
                    confirmed[id(d)] = time.perf_counter() - t0
            pending = [d for d in pending if id(d) not in confirmed]
            remaining = deadline - time.perf_counter()
            if not pending or remaining <= 0:
                break
            fds = []
            for d in pending:
                with contextlib.suppress(OSError, AttributeError, TypeError):  # a closed port
                    fds.append(d.fileno())
            if not fds:
                break
            select.select(fds, [], [], min(remaining, 0.01))
        events = []
        for i, (d, on) in enumerate(zip(self.drivers, was_on, strict=True)):
            if not on:
                continue
            values = {"robot": self.names[i], "port": d.port}
            if id(d) in confirmed:
                ms = confirmed[id(d)] * 1e3
                values["message"] = f"{d.port}: motors off, confirmed by the device in {ms:.1f} ms"
                events.append(EventRecord(self._t_s, "motors.off", 0, values))
            else:
                values["message"] = (
                    f"{d.port}: the device did not confirm motors off within "
                    f"{timeout_s * 1e3:.0f} ms: its motors may still be powered (cut its power)"
                )
                events.append(EventRecord(self._t_s, "motors.unconfirmed", 2, values))
        return events

    def close(self) -> None:
        """Motors off, ports closed; safe to call twice."""
        for d in self.drivers:
            d.close()
