"""The wall-clock loop's deadline policy seen from the device: a late tick is skipped, never
made up in a burst (ros2_control's controller manager's behaviour, docs/hardware.md)."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import time

import numpy as np
import pytest

from coopgrasp.recording.reader import read_log
from tests.backends.hardware.conftest import CLI, HW, emulate, port_overrides

pytestmark = [pytest.mark.slow, pytest.mark.wallclock]

RATE_HZ = 200  # 5 ms periods: a burst's commands (a round trip apart) are far inside one
PERIOD_NS = 1_000_000_000 // RATE_HZ
STALL_S = 0.05  # the loop gets no CPU for ten periods
# the motion off: this test is about when commands arrive, and the joint PID's gains are
# tuned for 1 kHz (at 200 Hz with a board's one-period delay they would shake the arm)
MOTION_OFF = [
    a
    for robot, n in (("parallel", 2), ("serial", 3))
    for key in ("kp", "kd", "ki")
    for a in ("--set", f"robots.{robot}.motion.{key}=[{', '.join(['0'] * n)}]")
]
PATIENT = ["--set", "backend.link_timeout_s=1.0", "--set", "safety.sensor_timeout_s=1.0"]


def _arrivals(path) -> dict[str, np.ndarray]:
    """Per robot: the emulator's read time (ns) of each COMMAND, in order."""
    out: dict[str, list[int]] = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            out.setdefault(row["robot"], []).append(int(row["read_ns"]))
    return {k: np.array(v) for k, v in out.items()}


def test_a_late_tick_is_skipped_not_repeated(tmp_path) -> None:
    """Stall the running loop (SIGSTOP) for ten periods: the device then sees the next command
    after the stall, then one a period, never two within half a period (the loop's old
    catch-up ran the missed ticks back to back: a burst of ten commands a round trip apart);
    the log counts the skipped periods."""
    record = tmp_path / "commands.csv"
    log = tmp_path / "late.mcap"
    rate = ["--set", f"rate_hz={RATE_HZ}"]
    with emulate(
        tmp_path,
        ["parallel", "serial"],
        "--watchdog-ms",
        "1000",
        *rate,
        "--record-commands",
        str(record),
    ) as emu:
        run = subprocess.Popen(
            [*CLI, "run", str(HW), "--out", str(log), "-q", "--duration", "3"]
            + [*port_overrides(emu.ports), *rate, *MOTION_OFF, *PATIENT, "--set", "expect={}"]
            + ["--set", "safety.max_consecutive_overruns=1000000"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 120
        while not log.exists() and run.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)  # the log is renamed from .partial at the loop's first flush
        time.sleep(0.5)
        os.kill(run.pid, signal.SIGSTOP)
        stalled_ns = time.perf_counter_ns()
        time.sleep(STALL_S)
        os.kill(run.pid, signal.SIGCONT)
        out, err = run.communicate(timeout=120)
        emu.proc.send_signal(signal.SIGINT)  # the emulator writes its record as it exits
        emu.proc.wait(timeout=20)
    # the run completes (it fails only its claim: with the motion off nothing touches the block)
    assert "Traceback" not in err and "safe stop" not in err, err
    assert "never touched the object" in err, err
    arrivals = _arrivals(record)
    assert set(arrivals) == {"parallel", "serial"}
    for robot, t in arrivals.items():
        gaps = np.diff(t)
        # the stall shows as one gap of at least its length, around the time it was made
        after = np.searchsorted(t, stalled_ns)
        assert 0 < after < len(t), robot
        assert t[after] - t[after - 1] >= STALL_S * 1e9, robot
        # ... and after it the device gets one command a period, never a burst of the missed
        # ones (the old catch-up: ten commands a round trip apart)
        burst = round(STALL_S * RATE_HZ)
        # (a few close pairs allowed: the machine's own hiccups — a tick's work preempted and
        # the next on time, or the emulator reading two at once, beside CPU-bound processes —
        # are not the burst, in which every one of the missed commands came close together)
        window = gaps[after : after + burst]
        assert np.sum(window < PERIOD_NS // 2) <= 3, (robot, window * 1e-6)
    data = read_log(log)
    timing = data.metadata["coopgrasp.loop_timing"]
    assert int(timing["skipped_periods"]) >= STALL_S * RATE_HZ - 1
    # every period either ran a tick or is counted as skipped, up to the run's duration
    assert data.count + int(timing["skipped_periods"]) <= 3 * RATE_HZ
