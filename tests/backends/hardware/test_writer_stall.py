"""A wall-clock loop never waits on its log: the log's writer process stopped (SIGSTOP) for a
second during stable_grasp_hw is a `recorder.lag` SAFE_STOP through the normal ramp, naming
the writer, while the commands keep going out (no board's watchdog cuts its motors)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from coopgrasp.recording.reader import read_log
from coopgrasp.recording.tools import log_info
from tests.backends.hardware.conftest import CLI, HW, emulate, port_overrides

pytestmark = [pytest.mark.slow, pytest.mark.wallclock]

PATIENT = ["--set", "backend.link_timeout_s=1.0", "--set", "safety.sensor_timeout_s=1.0"]
NO_OVERRUN_STOP = ["--set", "safety.max_consecutive_overruns=1000000"]


def writer_of(pid: int, timeout_s: float = 60) -> int:
    """The log writer process of the run `pid` (its child running coopgrasp.recording.process)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        for child in children:
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
            if b"coopgrasp.recording.process" in cmdline:
                return int(child)
        time.sleep(0.01)
    raise AssertionError("the run started no writer process")


# the 1 kHz loop must keep its deadlines while the writer is stopped: beside two CPU-bound
# processes on two cores it is behind by its own, and the test would measure the machine
@pytest.mark.quiet_machine
def test_a_stopped_writer_is_a_recorder_lag_stop_and_the_commands_go_on(tmp_path) -> None:
    log = tmp_path / "hw.mcap"
    with emulate(tmp_path, ["parallel", "serial"]) as emu:
        cmd = [*CLI, "run", str(HW), "--out", str(log), "-q", "--duration", "8"]
        cmd += [*port_overrides(emu.ports), *NO_OVERRUN_STOP, *PATIENT, "--set", "expect={}"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        writer = writer_of(proc.pid)
        emu.read_until("parallel: HELLO", 120)
        emu.read_until("serial: HELLO", 10)
        time.sleep(1.5)  # into the loop
        os.kill(writer, signal.SIGSTOP)
        time.sleep(1.0)
        os.kill(writer, signal.SIGCONT)
        out, err = proc.communicate(timeout=120)
        lines = emu.finish()
    assert proc.returncode == 1, err
    assert "Traceback" not in err, err
    # the loop went on commanding the boards while the writer was stopped
    assert not [line for line in lines if "watchdog" in line], lines
    assert f"recorder.lag: the log writer (process {writer})" in err, err
    info = log_info(log)
    assert info.finalized
    data = read_log(log)
    stops = [e for e in data.events if e.name == "safety.safe_stop"]
    assert [e.values["code"] for e in stops] == ["recorder.lag"], stops
    # through the normal ramp: the run went on for stop_ramp_s (1 s) after the stop, every
    # tick of it in the log
    assert data.count * (1 / 500) >= stops[0].t_s + 1.0
    assert {e.values["robot"] for e in data.events if e.name == "motors.off"} == {
        "parallel",
        "serial",
    }
