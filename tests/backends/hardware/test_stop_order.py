"""Every stop turns the motors off, confirmed by the device, before the log is finalised: read
from the emulated boards (their DISABLE record against the log's finalisation) on every way a
run ends: its end, a safe stop, Ctrl-C and SIGTERM."""

from __future__ import annotations

import re
import signal
import subprocess
import time

import pytest

from coopgrasp.recording.reader import read_log
from coopgrasp.recording.tools import log_info
from tests.backends.hardware.conftest import CLI, HW, emulate, port_overrides

pytestmark = [pytest.mark.slow, pytest.mark.wallclock]

# the host is given a second before its own link timeouts on a busy machine; the boards keep
# the experiment's 50 ms watchdog, which a late DISABLE trips
PATIENT = ["--set", "backend.link_timeout_s=1.0", "--set", "safety.sensor_timeout_s=1.0"]
NO_OVERRUN_STOP = ["--set", "safety.max_consecutive_overruns=1000000"]
DISABLE = re.compile(r"^(\w+): DISABLE from the host .*they were (on|already off); realtime (\d+)")

CASES = {
    # how the run is made to end -> (extra run arguments, signal sent mid-run, exit code)
    "end": ([], None, 0),
    # the forces reach ~1.3 N in the first seconds: over this limit, a SAFE_STOP
    "safe_stop": (["--set", "safety.max_force_n=0.6"], None, 1),
    "sigint": ([], signal.SIGINT, 130),
    "sigterm": ([], signal.SIGTERM, 143),
}


@pytest.mark.parametrize("case", list(CASES))
def test_every_stop_disables_the_motors_confirmed_before_the_log_is_finalised(
    tmp_path, case: str
) -> None:
    extra, sig, code = CASES[case]
    log = tmp_path / "hw.mcap"
    duration = "6" if sig is not None else "3"
    with emulate(tmp_path, ["parallel", "serial"]) as emu:
        cmd = [*CLI, "run", str(HW), "--out", str(log), "-q", "--duration", duration]
        cmd += [*port_overrides(emu.ports), *NO_OVERRUN_STOP, *PATIENT, "--set", "expect={}"]
        proc = subprocess.Popen(
            [*cmd, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        if sig is not None:
            emu.read_until("parallel: HELLO", 120)
            emu.read_until("serial: HELLO", 10)
            # into the loop (the boards are enabled at its first tick): the log has its final
            # name from the writer's first flush on; on a busy machine that takes a while
            deadline = time.monotonic() + 60
            while not log.exists() and time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.05)
            time.sleep(0.5)
            proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
        lines = emu.finish()
    assert proc.returncode == code, err
    assert "Traceback" not in err, err
    assert not [line for line in lines if "watchdog" in line], lines  # no board cut its motors
    finalised_ns = log.stat().st_mtime_ns  # the footer is the log's last write
    disabled = {}
    for line in lines:
        if m := DISABLE.match(line):
            disabled[m[1]] = (m[2], int(m[3]))
    assert set(disabled) == {"parallel", "serial"}, lines
    for robot, (was, at_ns) in disabled.items():
        assert was == "on", (robot, lines)
        # the boards stamp DISABLE with the coarse realtime clock a file's mtime is taken from:
        # received no later than the log's last write
        assert at_ns <= finalised_ns, (robot, at_ns, finalised_ns)
    assert log_info(log).finalized
    events = read_log(log).events
    off = [e for e in events if e.name == "motors.off"]
    assert {e.values["robot"] for e in off} == {"parallel", "serial"}, [e.name for e in events]
    assert not [e for e in events if e.name == "motors.unconfirmed"]


def test_a_board_that_does_not_confirm_motors_off_is_said_and_fails_the_run(tmp_path) -> None:
    """A hung firmware (stall: nothing in or out) never confirms DISABLE: the run stops on the
    host's link timeout, and says that board's motors may still be powered."""
    log = tmp_path / "hw.mcap"
    with emulate(tmp_path, ["parallel", "serial"], "--fault", "stall:serial@1") as emu:
        cmd = [*CLI, "run", str(HW), "--out", str(log), "-q", "--duration", "4"]
        cmd += [*port_overrides(emu.ports), *NO_OVERRUN_STOP, "--set", "expect={}"]
        cmd += ["--set", "backend.link_timeout_s=0.2", "--set", "safety.sensor_timeout_s=1.0"]
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        lines = emu.finish()
    assert out.returncode == 1, out.stderr
    port = str(emu.ports["serial"])
    assert f"{port}: the device did not confirm motors off" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr
    events = read_log(log).events
    unconfirmed = [e for e in events if e.name == "motors.unconfirmed"]
    assert [e.values["robot"] for e in unconfirmed] == ["serial"]
    assert [e.values["robot"] for e in events if e.name == "motors.off"] == ["parallel"]
    assert any(line.startswith("parallel: DISABLE from the host") for line in lines), lines
