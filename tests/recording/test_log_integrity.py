"""The log is written to an exclusive `.partial` until its first flush, which happens before the
loop starts; the file trails the loop by at most two flush periods; the shared History leaves
nothing in /dev/shm; a log that cannot be written stops the run before its first tick."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import open_recorder, run
from coopgrasp.recording.tools import log_info
from coopgrasp.recording.writer import LogWriter, leftover_partials, partial_path
from tests.conftest import ROOT

IDEAL = ROOT / "experiments" / "ideal_grasp.yaml"
CLI = [sys.executable, "-m", "coopgrasp.cli"]


def test_a_log_has_no_final_name_before_its_first_flush_and_is_exclusive(tmp_path) -> None:
    path = tmp_path / "a.mcap"
    w = LogWriter(path)
    assert partial_path(path).exists() and not path.exists()
    with pytest.raises(FileExistsError):  # a second writer never shares the file
        LogWriter(path)
    assert leftover_partials(tmp_path) == []  # locked: its writer is alive
    w.flush()
    assert path.exists() and not partial_path(path).exists()
    w.finish()
    assert log_info(path).finalized


def test_a_run_finished_before_any_flush_still_gets_its_name(tmp_path) -> None:
    path = tmp_path / "b.mcap"
    w = LogWriter(path)
    w.finish()
    assert path.exists() and not partial_path(path).exists() and log_info(path).finalized


@pytest.mark.slow
def test_a_dead_writer_s_partial_is_reported_and_refused(registries, tmp_path, cli) -> None:
    path = tmp_path / "c.mcap"
    partial_path(path).write_bytes(b"\x89MCAP0\r\n")  # what a run killed at its start leaves
    assert leftover_partials(tmp_path) == [partial_path(path)]
    proc = cli("run", IDEAL, "-q", "--duration", "0.1", "-o", path)
    # the name is taken (the log's claim is its .partial): refused up front, the fix named
    assert proc.returncode == 2, proc.stderr
    assert f"error: {partial_path(path)} was left by a run that died" in proc.stderr
    assert "coopgrasp log recover" in proc.stderr and "Traceback" not in proc.stderr
    assert not path.exists()  # the run did not start without a log
    other = tmp_path / "d.mcap"
    proc = cli("run", IDEAL, "-q", "--duration", "2", "-o", other)
    assert proc.returncode == 0 and "was left by a run that died" in proc.stderr


@pytest.mark.parametrize("writer", ["process", "thread"])
def test_the_file_trails_the_loop_by_at_most_two_flush_periods(registries, tmp_path, writer):
    """After flush(k) returns, the file on disk holds every row of the flush before it: a
    writer slower than the loop holds the loop back instead of queueing."""
    loaded = load_experiment(IDEAL, registries, ["duration_s=3", f"recording.writer={writer}"])
    runtime = build(loaded, registries)
    path = tmp_path / "lag.mcap"
    recorder, history = open_recorder(runtime, path)
    period = int(round(runtime.experiment.recording.flush_period_s * runtime.experiment.rate_hz))
    try:
        previous = 0
        for upto in range(period, history.capacity + 1, period):
            history.t_ns[previous:upto] = np.arange(previous, upto) * 1_000_000
            history.count = upto
            recorder.flush(upto)
            on_disk = log_info(path).topics["/grasp"][1]
            assert on_disk >= previous, (upto, on_disk)  # lag <= 2 periods
            previous = upto
    finally:
        recorder.close(history.count)
    assert log_info(path).topics["/grasp"][1] == history.capacity


def _group_maps(pgid: int) -> dict[int, str]:
    """/proc/<pid>/maps of every process in a process group."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            if os.getpgid(int(entry)) == pgid:
                out[int(entry)] = Path(f"/proc/{entry}/maps").read_text()
        except (OSError, ProcessLookupError):
            continue
    return out


@pytest.mark.slow
@pytest.mark.parametrize("group", [True, False])
def test_a_killed_run_leaves_no_shared_memory(tmp_path, group) -> None:
    """The loop and the writer share the History through an anonymous memory file (no name in
    /dev/shm), which the kernel frees with the last process mapping it: a SIGKILL (group: of
    the writer too) leaves nothing behind. Checked on the run's own mappings, since other
    programs may use /dev/shm meanwhile."""
    log = tmp_path / "k.mcap"
    proc = subprocess.Popen(
        [*CLI, "run", str(IDEAL), "-o", str(log), "-q", "--duration", "600"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.monotonic() + 60
    while not (log.exists() and log.stat().st_size > 100_000):
        assert time.monotonic() < deadline, "the run wrote nothing"
        time.sleep(0.05)
    maps = _group_maps(proc.pid)
    assert len(maps) == 2, maps.keys()  # the loop and its writer
    for text in maps.values():
        assert "memfd:coopgrasp-history" in text and "/dev/shm/" not in text
    if group:
        os.killpg(proc.pid, signal.SIGKILL)
    else:
        proc.kill()
    proc.wait(timeout=30)
    deadline = time.monotonic() + 60
    while _group_maps(proc.pid):  # the writer, if it survived, finishes the file and ends
        assert time.monotonic() < deadline, "the writer did not end"
        time.sleep(0.05)
    assert log_info(log).finalized == (not group)


def test_a_device_as_the_log_stops_the_run_before_its_first_tick(registries, tmp_path) -> None:
    """A log is a regular file: a device or a FIFO given as one (here through the Python
    API, which the CLI's up-front refusal does not guard) is never opened (a FIFO's open
    would block) and the loop never starts (the run holds no tick)."""
    fifo = tmp_path / "log.mcap"
    os.mkfifo(fifo)
    for target, what in ((Path("/dev/full"), "a character device"), (fifo, "a FIFO")):
        runtime = build(load_experiment(IDEAL, registries, ["duration_s=5"]), registries)
        result = run(runtime, log_path=target)
        assert result.status == "failed" and result.ticks == 0
        assert f"cannot write the log {target}: it is {what}" in result.error, result.error
        assert [e.name for e in result.events] == ["recorder.io_error"]
    assert Path("/dev/full").is_char_device()  # never renamed onto


def test_a_file_size_limit_below_the_header_stops_the_run_before_its_first_tick(tmp_path):
    import resource

    log = tmp_path / "small.mcap"

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (2_000, 2_000))

    proc = subprocess.run(
        [*CLI, "run", str(IDEAL), "-o", str(log), "-q", "--duration", "5"],
        capture_output=True,
        text=True,
        preexec_fn=limit,
        timeout=300,
    )
    assert proc.returncode == 1, proc.stderr
    assert "run failed at t = 0.000 s: cannot write the log" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not log.exists() and not partial_path(log).exists()
