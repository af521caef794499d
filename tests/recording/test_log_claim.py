"""One run per log name: the name is claimed atomically before the run starts and refused
while another run holds it; outputs that are not regular files are refused up front; an
unwritable folder is the same one-line error (exit 2) with and without `-o`."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coopgrasp.recording.scan import is_finalized
from coopgrasp.recording.tools import log_info
from coopgrasp.recording.writer import (
    LogClaimed,
    LogWriter,
    partial_path,
    reserve_log,
)
from tests.conftest import ROOT

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")
CLI = [sys.executable, "-m", "coopgrasp.cli"]
HANG_GUARD_S = 300  # a hang guard only


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*CLI, *args], capture_output=True, text=True, timeout=HANG_GUARD_S, env=_env(), cwd=cwd
    )


# --- the claim itself --------------------------------------------------------------------


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(runs=st.integers(2, 8), force=st.booleans(), exists=st.booleans())
def test_of_runs_claiming_one_name_at_once_exactly_one_gets_it(
    tmp_path_factory, runs, force, exists
) -> None:
    """Threads released together (each a run's claim): one reservation, the others refused
    with the reason; with an existing log and no --force, none."""
    path = tmp_path_factory.mktemp("claim") / "run.mcap"
    if exists:
        path.write_bytes(b"an earlier log")
    barrier = threading.Barrier(runs)
    outcomes: list[str] = []

    def claim() -> None:
        barrier.wait()
        try:
            reserve_log(path, force=force)
            outcomes.append("claimed")
        except LogClaimed as exc:
            outcomes.append(str(exc))

    threads = [threading.Thread(target=claim) for _ in range(runs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(outcomes) == runs, outcomes  # every claim answered (none raised otherwise)
    won = outcomes.count("claimed")
    assert won == (0 if exists and not force else 1), outcomes
    for why in outcomes:
        assert why == "claimed" or str(path) in why, why
    if won:
        assert partial_path(path).is_file() and partial_path(path).stat().st_size == 0


def test_a_name_is_held_from_the_claim_to_the_end_of_its_writer(tmp_path) -> None:
    path = tmp_path / "run.mcap"
    reserve_log(path)
    with pytest.raises(LogClaimed, match="has just claimed"):
        reserve_log(path, force=True)
    writer = LogWriter(path)  # the run's writer takes the reservation over ...
    writer.flush()  # ... and publishes the log under its final name
    assert path.is_file() and not partial_path(path).exists()
    with pytest.raises(LogClaimed, match="being written by another run"):
        reserve_log(path, force=True)  # --force does not take a log a run is writing
    writer.finish()
    with pytest.raises(LogClaimed, match="exists; pass --force"):
        reserve_log(path)
    reserve_log(path, force=True)  # a finished log may be overwritten on request


def test_a_dead_runs_leftover_and_a_stale_reservation(tmp_path) -> None:
    path = tmp_path / "run.mcap"
    partial = partial_path(path)
    partial.write_bytes(b"\x89MCAP0\r\n half a log")
    with pytest.raises(LogClaimed, match="left by a run that died"):
        reserve_log(path)
    partial.write_bytes(b"")
    old = time.time() - 3600
    os.utime(partial, (old, old))  # a reservation an hour old: its run died before writing
    reserve_log(path)
    assert time.time() - partial.stat().st_mtime < 60  # claimed again, and fresh


# --- the command line ----------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("offset_s", [0.0, 0.3, 0.9])
def test_two_runs_onto_one_out_one_runs_the_other_refuses(tmp_path, offset_s) -> None:
    """The outsider's case: two runs onto the same -o, the second `offset_s` later (before
    the fix both exited 0 and the first run's log was lost). Now one runs to the end, the
    other exits 2 naming the log, and the log is the one run's, whole."""
    log = tmp_path / "shared.mcap"
    args = [*CLI, "run", IDEAL, "--duration", "20", "-q", "-o", str(log)]
    first = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(offset_s)
    second = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    results = [(p.wait(timeout=HANG_GUARD_S), p.stderr.read()) for p in (first, second)]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    refused = next(err for code, err in results if code == 2)
    lines = refused.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(log) in lines[0], refused
    assert is_finalized(log)
    info = log_info(log)
    assert abs(info.duration_s - 20.0) < 0.01 and not info.damage
    assert not partial_path(log).exists()


def test_a_fifo_as_the_log_is_refused_up_front(tmp_path) -> None:
    """Before: exit 1 after 241 s and an orphan writer blocked in open() forever."""
    fifo = tmp_path / "log.mcap"
    os.mkfifo(fifo)
    proc = subprocess.Popen(
        [*CLI, "run", IDEAL, "--duration", "1", "-q", "-o", str(fifo)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    try:
        _, err = proc.communicate(timeout=HANG_GUARD_S)
    finally:
        children = [] if proc.poll() is not None else psutil.Process(proc.pid).children(True)
        for child in children:
            child.kill()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 2, err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("coopgrasp: running")]
    assert lines == [
        f"error: --out {fifo} is a FIFO (named pipe), not a regular file; give a file name"
    ]
    assert not partial_path(fifo).exists()


@pytest.fixture
def read_only(tmp_path):
    """A read-only file system at tmp_path/ro (a tmpfs mounted ro; root cannot write it
    either), unmounted afterwards."""
    ro = tmp_path / "ro"
    ro.mkdir()
    res = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(ro)], capture_output=True
    )
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode().strip()}")
    try:
        yield ro
    finally:
        subprocess.run(["umount", "-l", str(ro)], check=False)


@pytest.mark.slow
def test_a_read_only_log_folder_is_exit_2_with_and_without_out(tmp_path, read_only) -> None:
    """Before: exit 1 with -o (the writer's error), 2 by default (the name's reservation)."""
    (tmp_path / "logs").symlink_to(read_only, target_is_directory=True)
    by_default = _cli("run", IDEAL, "--duration", "1", "-q", cwd=tmp_path)
    with_out = _cli("run", IDEAL, "--duration", "1", "-q", "-o", str(read_only / "x.mcap"))
    for res in (by_default, with_out):
        assert res.returncode == 2, res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: cannot write "), res.stderr
        assert lines[0].endswith(".mcap: Read-only file system"), lines[0]
        assert ".partial" not in lines[0]
