"""A crash, a kill or a full disk leaves a readable log; signals leave a finalized one."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time

import pytest

from coopgrasp.recording.reader import UnfinalizedLogWarning, read_log
from coopgrasp.recording.tools import log_info, recover
from tests.conftest import ROOT

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")
CLI = [sys.executable, "-m", "coopgrasp.cli"]


def _start(log, *extra: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [*CLI, "run", IDEAL, "--out", str(log), "-q", "--duration", "600", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _wait_for_data(log, minimum: int = 200_000) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if log.exists() and log.stat().st_size > minimum:
            return
        time.sleep(0.05)
    raise AssertionError("the run wrote nothing")


def _per_tick_counts(info) -> dict[str, int]:
    return {
        t: c
        for t, (_, c) in info.topics.items()
        if t.endswith(("controller_state", "/force", "/object/pose", "/grasp"))
    }


@pytest.mark.slow
def test_sigkill_of_the_loop_leaves_a_finalized_log(tmp_path) -> None:
    """The writer process outlives the loop's process and finishes the file with what was
    flushed to it."""
    log = tmp_path / "killed.mcap"
    proc = _start(log)
    _wait_for_data(log)
    proc.kill()
    proc.wait(timeout=30)
    deadline = time.monotonic() + 60
    while not log_info(log).finalized:
        assert time.monotonic() < deadline, "the writer did not finish the file"
        time.sleep(0.1)
    info = log_info(log)
    counts = _per_tick_counts(info)
    assert len(set(counts.values())) == 1, counts  # whole flush batches only
    assert min(counts.values()) >= 250
    assert "experiment.yaml" in info.attachments
    assert read_log(log).count == min(counts.values())


@pytest.mark.slow
def test_sigkill_of_everything_leaves_every_flushed_record_recoverable(tmp_path) -> None:
    """Loop and writer killed at once (the process group): nothing finalises the file."""
    log = tmp_path / "killed.mcap"
    proc = _start(log, start_new_session=True)
    _wait_for_data(log)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    time.sleep(0.2)  # the writer, killed too, is gone
    info = log_info(log)
    assert not info.finalized
    with pytest.warns(UnfinalizedLogWarning):
        data = read_log(log)  # coopgrasp's reader falls back to a linear read
    assert data.count > 0
    out = tmp_path / "recovered.mcap"
    rec = recover(log, out)
    assert rec.finalized
    counts = _per_tick_counts(rec)
    # every per-tick topic holds the same ticks, but for the one a full chunk may have split
    assert max(counts.values()) - min(counts.values()) <= 1, counts
    n = min(counts.values())
    assert n >= 250  # at least one whole flush batch (0.25 s) reached the disk
    assert rec.duration_s == pytest.approx((max(counts.values()) - 1) / 1000)
    assert "experiment.yaml" in rec.attachments
    assert read_log(out).count in (n, n + 1)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_sigterm_and_sigint_finish_the_file(tmp_path, sig, code) -> None:
    log = tmp_path / "stopped.mcap"
    proc = _start(log)
    _wait_for_data(log)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert "the log is finalised" in err and "Traceback" not in err
    info = log_info(log)
    assert info.finalized and info.messages > 0


def test_a_full_disk_stops_the_run_cleanly_and_leaves_a_recoverable_file(tmp_path) -> None:
    """RLIMIT_FSIZE makes the kernel refuse writes past 300 kB: a real OSError (EFBIG)."""
    log = tmp_path / "full.mcap"

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, 300_000))

    proc = _start(log, preexec_fn=limit)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    assert "cannot write the log" in err and "Traceback" not in err
    assert "recorder.io_error" in err  # the event, in the summary (the log itself is full)
    assert os.path.getsize(log) <= 300_000
    rec = recover(log, tmp_path / "rescued.mcap")
    assert rec.messages > 0


@pytest.mark.parametrize("device", ["/dev/full", "/dev/null"])
def test_a_device_as_the_log_is_refused_before_the_run(device) -> None:
    """A log is a regular file: a device given as `--out` (once written in place: /dev/full
    then stood in for a full disk, which tests/recording/test_full_disk.py now fills for
    real) is refused up front, exit 2, before anything is built or started."""
    proc = subprocess.Popen(
        [*CLI, "run", IDEAL, "--out", device, "-q", "--duration", "60"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    # one line (after the Python path's note where the native one is off), no traceback
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("coopgrasp: running")]
    assert lines == [
        f"error: --out {device} is a character device, not a regular file; give a file name"
    ]
