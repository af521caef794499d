"""The serial driver against `coopgrasp emulate` in its own process, over real ptys."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from coopgrasp.backends.hardware.driver import DriverContext
from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.core.errors import BuildError
from coopgrasp.pipeline.build import robot_kinematics
from tests.backends.hardware.conftest import HW, emulate

pytestmark = pytest.mark.wallclock  # against emulator processes, on the wall clock
#: the board's watchdog where it is not what a test checks: a busy machine may keep the host
#: from its next command for longer than the experiment's 50 ms
PATIENT_BOARD = ("--watchdog-ms", "1000")


def make_driver(robot: str, port: Path, n_joints: int | None = None, *overrides: str):
    """The experiment's driver of `robot`, pointed at `port` (not opened)."""
    reg = default_registries(plugins=False)
    loaded = load_experiment(HW, reg, [f"robots.{robot}.driver.port={port}", *overrides])
    entry = loaded.model.robots[robot]
    kin = robot_kinematics(entry, ("robots", robot))
    m = kin.robot
    home = kin.home_q[kin.act].copy()
    n = n_joints or kin.n_actuated
    ctx = DriverContext(
        robot, ("robots", robot, "driver"), n, home[:n], m.effort[m.actuated][:n], 0.002
    )
    return reg.driver.create(entry.driver, ctx), home


def _exchange(driver, states: int, guard_s: float = 60.0) -> list[np.ndarray]:
    """Command until `states` good states have arrived (counted, not timed: a busy machine
    only makes it slower); the guard only stops a hang. Returns the q of each state used."""
    used = []
    end = time.monotonic() + guard_s
    while driver.stats.states < states and time.monotonic() < end and not driver.fault:
        if driver.poll():
            used.append(driver.q_rad.copy())
        driver.command(np.zeros(driver.n))
        time.sleep(0.002)
    assert driver.stats.states >= states, (driver.stats, driver.fault)
    return used


def test_handshake_then_states_at_home(tmp_path) -> None:
    with emulate(tmp_path, ["serial"]) as emu:
        driver, home = make_driver("serial", emu.ports["serial"])
        driver.open()
        try:
            assert driver.ack.version == 1 and driver.ack.joints == 3
            assert driver.ack.watchdog_ms == 50
            assert driver.wait_state(2.0)
            # the board counts from home: one encoder count of error at most
            res = 2 * math.pi / (4000 * 19)
            assert np.max(np.abs(driver.q_rad - home)) <= res
            assert driver.force_n == pytest.approx(0.0, abs=0.02)
            _exchange(driver, 150)
            assert driver.stats.errors == 0
            assert not driver.fault
        finally:
            driver.close()


def test_a_different_protocol_version_is_refused_at_the_handshake(tmp_path) -> None:
    with emulate(tmp_path, ["serial"], "--protocol-version", "2") as emu:
        driver, _ = make_driver("serial", emu.ports["serial"])
        with pytest.raises(BuildError) as err:
            driver.open()
    assert err.value.path == ("robots", "serial", "driver", "port")
    assert "speaks protocol version 2" in err.value.message
    assert str(emu.ports["serial"]) in err.value.message


def test_a_different_joint_count_is_refused_at_the_handshake(tmp_path) -> None:
    with emulate(tmp_path, ["serial"]) as emu:
        driver, _ = make_driver(
            "serial", emu.ports["serial"], 2, "robots.serial.driver.gear_ratio=[19, 19]"
        )
        with pytest.raises(BuildError, match="drives 3 joints, the robot spec has 2"):
            driver.open()


def test_a_missing_port_is_a_located_error(tmp_path) -> None:
    driver, _ = make_driver("serial", tmp_path / "nothing.tty")
    with pytest.raises(BuildError) as err:
        driver.open()
    assert "cannot open" in err.value.message and "nothing.tty" in err.value.message


@pytest.mark.slow
def test_corrupted_frames_are_counted_and_never_used(tmp_path) -> None:
    with emulate(tmp_path, ["serial"], "--fault", "crc@0+100%30", *PATIENT_BOARD) as emu:
        driver, home = make_driver("serial", emu.ports["serial"])
        driver.open()
        try:
            used = _exchange(driver, 200)
            s = driver.stats
            assert s.crc_errors > 30, s  # 30 % of the frames: ~86 expected
            # a third of the frames is corrupt: were one used, q would jump (the flipped byte
            # is in the time stamp or the counts)
            q = np.array(used)
            assert np.all(np.isfinite(q))
            assert np.max(np.abs(q - home)) < 0.05
            assert not driver.fault
        finally:
            driver.close()


def test_the_device_watchdog_cuts_the_motors_when_commands_stop(tmp_path) -> None:
    with emulate(tmp_path, ["serial"]) as emu:
        driver, _ = make_driver("serial", emu.ports["serial"])
        driver.open()
        try:
            _exchange(driver, 50)
            assert not driver.fault
            time.sleep(0.2)  # the host stalls past the device's 50 ms
            # the states the device sent before its watchdog tripped come first; on a busy
            # machine the emulator may notice the silence late (5 s: a hang guard only)
            deadline = time.monotonic() + 5.0
            while not driver.fault and time.monotonic() < deadline:
                driver.wait_state(0.2)
            assert driver.fault_code == "link.device_watchdog"
            assert str(emu.ports["serial"]) in driver.fault
        finally:
            driver.close()
        emu.read_until("watchdog: no command for 50 ms", 5)


@pytest.mark.slow
def test_the_device_watchdog_turns_the_motors_off_when_the_host_dies(tmp_path) -> None:
    with emulate(tmp_path, ["serial"]) as emu:
        host = f"""
import os, time, numpy as np
from pathlib import Path
from tests.backends.hardware.test_serial_driver import make_driver
d, _ = make_driver("serial", Path({str(emu.ports["serial"])!r}))
d.open()
for _ in range(100):
    d.poll(); d.command(np.full(3, 0.01)); time.sleep(0.002)
print("commanded", flush=True)
os._exit(0)  # dies: no DISABLE, no close
"""
        out = subprocess.run(
            [sys.executable, "-c", host], capture_output=True, text=True, timeout=60
        )
        assert "commanded" in out.stdout, out.stderr
        line = emu.read_until("watchdog:", 5)
        assert "motors off" in line


def test_lost_frames_show_as_sequence_gaps(tmp_path) -> None:
    with emulate(tmp_path, ["serial"], "--fault", "drop@0+100%25", *PATIENT_BOARD) as emu:
        driver, _ = make_driver("serial", emu.ports["serial"])
        driver.open()
        try:
            _exchange(driver, 200)
            s = driver.stats
            assert s.sequence_gaps > 20 and s.crc_errors == 0, s  # 25 %: ~67 expected
        finally:
            driver.close()


def test_the_drivers_arithmetic_is_convert_s_to_the_bit(tmp_path) -> None:
    """The driver's per-tick path (Python floats, layouts compiled once) gives exactly the
    numbers of convert.py's formulas and protocol.py's payloads, and rejects what they reject."""
    from coopgrasp.backends.hardware import convert
    from coopgrasp.backends.hardware import protocol as proto

    driver, home = make_driver("serial", tmp_path / "none")  # never opened: no frame leaves
    s, rng = driver.scaling, np.random.default_rng(11)
    q_ref, dq_ref = driver.q_rad.copy(), driver.dq_rad_s.copy()
    time_us, last = 1000, None
    for _ in range(500):
        counts = tuple(int(c) for c in rng.integers(-(2**31), 2**31 - 1, driver.n))
        time_us = (time_us + int(rng.integers(1, 5000))) & 0xFFFFFFFF
        adc = int(rng.integers(0, s.adc_max + 1))
        assert driver._take_state(proto.State(time_us, counts, adc, 1, 7).pack())
        q = convert.counts_to_rad(s, counts)
        if last is not None:
            dt = ((time_us - last) & 0xFFFFFFFF) * 1e-6
            blend = 1.0 - math.exp(-dt / driver._velocity_tau_s)
            dq_ref += blend * ((q - q_ref) / dt - dq_ref)
        q_ref[:], last = q, time_us
        assert driver.q_rad.tolist() == q_ref.tolist()
        assert driver.dq_rad_s.tolist() == dq_ref.tolist()
        assert driver.force_n == convert.adc_to_force(s, adc) and driver.acked == 7
    rejected = driver.stats.rejected
    assert not driver._take_state(proto.State(time_us + 1, (1, 2), 0, 1).pack())  # 2 joints
    assert not driver._take_state(proto.State(time_us + 1, (1, 2, 3), s.adc_max + 1, 1).pack())
    assert not driver._take_state(proto.State(time_us, (1, 2, 3), 0, 1).pack())  # repeated time
    assert not driver._take_state(b"\x00" * 5)
    assert driver.stats.rejected == rejected + 4
    full = s.torque_full_scale_nm
    for _ in range(500):
        tau = rng.uniform(-1.5, 1.5, driver.n) * full
        tau[rng.random(driver.n) < 0.2] = (rng.integers(-1000, 1000) + 0.5) / 1000 * full[0]
        applied = driver.command(tau).copy()
        values = convert.torque_to_command(s, tau)
        assert applied.tolist() == convert.command_to_torque(s, tuple(values)).tolist()
    assert proto.Command(True, (1, -2, 3)).pack() == driver._command_layout.pack(1, 3, 1, -2, 3)


def test_the_device_clock_says_how_long_each_command_was_applied(tmp_path) -> None:
    """command_held_s: the device time between the first states acknowledging two commands
    in a row (states that repeat an acknowledgement, or acknowledge none, do not count)."""
    from coopgrasp.backends.hardware import protocol as proto

    driver, _ = make_driver("serial", tmp_path / "none")
    for time_us, ack in [(1000, proto.NO_ACK), (2000, 0), (3000, 0), (4000, 1), (9000, 2)]:
        assert driver._take_state(proto.State(time_us, (0, 0, 0), 0, 1, ack).pack())
        if time_us == 2000:
            assert math.isnan(driver.command_held_s)  # one command acknowledged so far
    assert driver.command_held_s == pytest.approx(0.005) and driver.acked == 2
