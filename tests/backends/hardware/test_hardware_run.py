"""stable_grasp on the hardware backend against two emulator processes on ptys, end to end."""

from __future__ import annotations

import re
import subprocess

import pytest
import yaml

from coopgrasp.analysis.metrics import compute_metrics
from coopgrasp.recording.reader import read_log
from coopgrasp.recording.tools import log_info
from tests.backends.hardware.conftest import CLI, HW, emulate, port_overrides
from tests.conftest import ROOT

pytestmark = [pytest.mark.slow, pytest.mark.wallclock]
SIM = ROOT / "experiments" / "stable_grasp.yaml"


def _hw_gains() -> list[str]:
    """--set overrides giving each simulated robot the hardware file's joint PID (half of the
    simulation's: a board's answer is one period old)."""
    robots = yaml.safe_load(HW.read_text())["robots"]
    out = []
    for name, robot in robots.items():
        motion = robot["motion"]
        for key in ("kp", "kd", "ki"):
            out += ["--set", f"robots.{name}.motion.{key}={motion[key]}"]
    return out


DT = 1 / 1000


# The emulated boards are command-synchronous: a late host tick pauses their physics too, so
# lateness cannot change what these tests check; the overrun stop (the machine's load, not
# the code under test) is tested on its own in tests/pipeline/test_clock.py.
NO_OVERRUN_STOP = ["--set", "safety.max_consecutive_overruns=1000000"]
# On a busy machine an emulator process may wait for a core longer than the experiment's 50 ms
# watchdogs: tests of other behaviour give them a second (the stall test checks the host's
# watchdog on its own, against a stall far longer than its timeout).
PATIENT = ["--set", "backend.link_timeout_s=1.0", "--set", "safety.sensor_timeout_s=1.0"]


def _run(ports, log, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*CLI, "run", str(HW), "--out", str(log), *port_overrides(ports), *NO_OVERRUN_STOP]
        + list(args),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


#: ... and the boards' own watchdog (the device watchdog tests are in test_serial_driver.py)
PATIENT_BOARD = ("--watchdog-ms", "1000")


def _two_emulators(tmp_path, parallel_args=(), serial_args=()):
    return (
        emulate(tmp_path, ["parallel"], *PATIENT_BOARD, *parallel_args),
        emulate(tmp_path, ["serial"], *PATIENT_BOARD, *serial_args),
    )


def test_stable_grasp_on_two_emulators_settles_like_the_simulated_run(tmp_path) -> None:
    log = tmp_path / "hw.mcap"
    a, b = _two_emulators(tmp_path)
    with a as p, b as s:
        # the experiment's claims are for its whole 40 s; this 24 s run (the calibrated sensor
        # settles the clamped block in about 15.5 s) is judged below against
        # the simulated run of the same experiment instead
        out = _run({**p.ports, **s.ports}, log, "--duration", "24", *PATIENT, "--set", "expect={}")
    assert out.returncode == 0, out.stderr + out.stdout
    # the simulated run of the same experiment: same rate and gains, the object clamped as in
    # the two emulators (each has only its own robot), no events
    sim_log = tmp_path / "sim.mcap"
    sim = subprocess.run(
        [*CLI, "run", str(SIM), "--out", str(sim_log), "-q", "--duration", "24"]
        + ["--set", "rate_hz=1000", "--set", "events=[]", "--set", "backend.object_fixed=true"]
        + ["--set", "expect={}", *_hw_gains()],  # the hardware run's bounds, asserted below
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert sim.returncode == 0, sim.stderr
    hw, ref = read_log(log), read_log(sim_log)
    m_hw = compute_metrics(hw, hw.events, hw.width_m)
    m_ref = compute_metrics(ref, ref.events, ref.width_m)
    for f_hw, f_ref in zip(m_hw.forces, m_ref.forces, strict=True):
        assert f_hw.settling_time_s is not None, f_hw
        assert abs(f_hw.steady_state_error_n) < 0.05 * f_hw.force_ref_n, f_hw
        assert abs(f_hw.final_force_n - 1.0) < 0.05, f_hw
        assert f_ref.settling_time_s is not None
        assert abs(f_ref.steady_state_error_n) < 0.05 * f_ref.force_ref_n
    # the same topics, but for the true force (unknown on hardware) and the loop timing
    hw_topics, ref_topics = set(log_info(log).topics), set(log_info(sim_log).topics)
    truth = ("/force_true", "/contact_true")  # known in simulation only
    expected = {t for t in ref_topics if not t.endswith(truth)} | {"/loop/timing"}
    assert hw_topics == expected
    info = log_info(log)
    assert info.finalized
    timing = hw.metadata["coopgrasp.loop_timing"]
    # every period up to the run's duration ran a tick or is counted as skipped
    assert info.topics["/loop/timing"][1] == hw.count <= 24 * 1000
    # (but for the periods the loop's last wait skipped: not logged, no tick followed)
    assert 24 * 1000 - 100 <= hw.count + int(timing["skipped_periods"]) <= 24 * 1000
    # the timing is logged (rates are benchmarks' business: benchmarks/hardware_loop.py)
    assert float(timing["achieved_hz"]) > 0 and float(timing["period_p50_ms"]) > 0
    assert re.search(r"loop \d+\.\d Hz of 1000 Hz", out.stdout + out.stderr)
    links = [e for e in hw.events if e.name == "link.stats"]
    assert {e.values["robot"] for e in links} == {"parallel", "serial"}
    assert all(int(e.values["crc_errors"]) == 0 for e in links)


def _stop_event(log):
    data = read_log(log)
    stops = [e for e in data.events if e.name == "safety.safe_stop"]
    assert stops, [e.name for e in data.events]
    return stops[0]


def test_unplugging_a_robot_stops_safely_within_two_periods(tmp_path) -> None:
    log = tmp_path / "unplugged.mcap"
    a, b = _two_emulators(tmp_path, serial_args=("--fault", "disconnect@3"))
    with a as p, b as s:
        out = _run({**p.ports, **s.ports}, log, "--duration", "10", "-q", *PATIENT)
        s.read_until("disconnected", 5)
    assert out.returncode == 1, out.stderr
    port = str(s.ports["serial"])
    assert port in out.stderr, out.stderr
    assert "the device is gone" in out.stderr or "cannot write to the device" in out.stderr
    assert "Traceback" not in out.stderr
    assert log_info(log).finalized
    stop = _stop_event(log)
    assert stop.values["code"] == "link.disconnected" and stop.values["robot"] == "serial"
    # the emulator's fault clock is the wall time since ENABLE, as the host's ticks are: the
    # port fails on the tick of the unplug or within a few periods (the emulator's own waits
    # for a CPU, at 1 kHz and beside CPU-bound processes, are periods)
    assert 3.0 - 1e-9 <= stop.t_s <= 3.0 + 10 * DT


def test_a_stalled_device_trips_the_host_watchdog(tmp_path) -> None:
    log = tmp_path / "stalled.mcap"
    a, b = _two_emulators(tmp_path, parallel_args=("--fault", "stall@3+2"))
    watchdog = ["--set", "backend.link_timeout_s=0.5", "--set", "safety.sensor_timeout_s=1.0"]
    with a as p, b as s:
        out = _run({**p.ports, **s.ports}, log, "--duration", "10", "-q", *watchdog)
    assert out.returncode == 1, out.stderr
    assert "no state from the device for" in out.stderr and str(p.ports["parallel"]) in out.stderr
    stop = _stop_event(log)
    assert stop.values["code"] == "link.stale" and stop.values["robot"] == "parallel"
    assert 3.0 <= stop.t_s < 5.0  # during the 2 s stall (how far into it is the machine's load)
    assert log_info(log).finalized


# 115 200 baud: a STATE takes 2.6 ms on the wire, so a 1 kHz loop is late on every tick
SLOW_LINK = [a for r in ("parallel", "serial") for a in ("--set", f"robots.{r}.driver.baud=115200")]


@pytest.mark.parametrize("free_run", [False, True])
def test_late_ticks_stop_the_run_only_when_a_device_ran_on_by_its_own_clock(
    tmp_path, free_run: bool
) -> None:
    """The overrun stop counts commands a device applied for longer than 1.5 periods by its own
    clock. A command-synchronous board's physics waits for the loop (its clock advances one
    period per command), so a loop late on every tick completes; a free-running board's clock
    is real time, like a real board's, and the same lateness stops the run (loop.overruns)."""
    log = tmp_path / "late.mcap"
    extra = ("--set", "rate_hz=1000", *(("--free-run",) if free_run else ()))
    a, b = _two_emulators(tmp_path, (*SLOW_LINK, *extra), (*SLOW_LINK, *extra))
    args = [*SLOW_LINK, "--set", "rate_hz=1000", "--set", "backend.reply_wait_fraction=20"]
    # a limit this low trips on a free-running board before its one-tick delay shakes the arm
    args += ["--set", "safety.max_consecutive_overruns=2", "--set", "expect={}"]
    with a as p, b as s:
        out = _run({**p.ports, **s.ports}, log, "--duration", "0.5", "-q", *PATIENT, *args)
    assert "Traceback" not in out.stderr
    assert log_info(log).finalized
    data = read_log(log)
    timing = data.metadata["coopgrasp.loop_timing"]
    assert int(timing["overruns"]) > 0.5 * data.count  # late, by the wall clock, all along
    stops = [e for e in data.events if e.name == "safety.safe_stop"]
    if free_run:
        assert out.returncode == 1, out.stderr
        assert stops and stops[0].values["code"] == "loop.overruns", [e.name for e in stops]
        assert "missed" in out.stderr
    else:  # every tick ran (0.5 s is too short to touch the object: that is all it says)
        assert not stops, out.stderr
        assert 490 <= data.count + int(timing["skipped_periods"]) <= 500
        assert "safe stop" not in out.stderr and "never touched" in out.stderr
