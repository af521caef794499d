"""Signals at random moments from a run's start to its exit, to the process or its group:
the log is always finalized, or recoverable with every flushed tick, or absent (nothing
under its final name: a `.partial` at most, which the next run reports)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coopgrasp.recording.tools import log_info, recover
from coopgrasp.recording.writer import partial_path
from tests.conftest import ROOT

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")
CLI = [sys.executable, "-m", "coopgrasp.cli"]
PER_TICK = ("controller_state", "/force", "/force_true", "/object/pose", "/grasp")


def _gone(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False


def _per_tick(info) -> dict[str, int]:
    return {t: c for t, (_, c) in info.topics.items() if t.endswith(PER_TICK)}


@pytest.mark.slow
@settings(
    max_examples=24,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    sig=st.sampled_from([signal.SIGINT, signal.SIGTERM, signal.SIGKILL]),
    group=st.booleans(),
    # from the interpreter's start to past the run's end (about 2.5 s on this machine)
    delay_s=st.one_of(st.floats(0.0, 0.3), st.floats(0.0, 3.5)),
)
def test_any_signal_at_any_moment_leaves_a_good_log_or_none(tmp_path_factory, sig, group, delay_s):
    folder = tmp_path_factory.mktemp("sig")
    log = folder / "run.mcap"
    proc = subprocess.Popen(
        [*CLI, "run", IDEAL, "-o", str(log), "-q", "--duration", "3"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    _handlers_installed(proc.pid)
    time.sleep(delay_s)
    try:
        if group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
    except ProcessLookupError:
        pass  # it had ended already
    _, err = proc.communicate(timeout=300)
    deadline = time.monotonic() + 120
    while not _gone(proc.pid):  # a surviving writer finishes the file
        assert time.monotonic() < deadline, "the writer did not end"
        time.sleep(0.05)
    if not log.exists():
        return  # nothing under the final name (a .partial at most)
    info = log_info(log)  # never an empty or unreadable file under the final name
    assert info.profile == "ros2"
    assert "experiment.yaml" in info.attachments
    if not info.finalized:
        info = recover(log, folder / "recovered.mcap")
        assert info.finalized
    counts = _per_tick(info)
    if counts:  # whole flush batches (a chunk boundary may split the last tick's topics)
        assert max(counts.values()) - min(counts.values()) <= 1, counts
    assert not partial_path(log).exists()
    if proc.returncode == 0:
        assert log_info(log).finalized and min(counts.values()) == 3000
    assert "Traceback" not in err, err
    if sig != signal.SIGKILL:
        assert proc.returncode in (0, 128 + sig), (proc.returncode, err)


def _handlers_installed(pid: int, timeout_s: float = 30) -> None:
    """Wait until the process catches SIGTERM: coopgrasp's handlers are installed (its first
    lines; before them only the interpreter's own start, ~50 ms, which no program can cover)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/status") as f:
                caught = next(line for line in f if line.startswith("SigCgt:"))
        except (FileNotFoundError, StopIteration, ProcessLookupError):
            return  # it has ended
        if int(caught.split()[1], 16) & (1 << (signal.SIGTERM - 1)):
            return
        time.sleep(0.001)


RUNS = {
    # a run and its duration on this machine, about (s): the delays cover its whole life
    "ideal": ([IDEAL, "--duration", "3"], 3.0),
    "mujoco": (
        [str(ROOT / "experiments" / "stable_grasp.yaml"), "--backend", "mujoco"]
        + ["--duration", "4", "--set", "expect={}"],
        9.0,
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("which", list(RUNS))
def test_sigint_and_sigterm_at_random_moments_exit_cleanly(tmp_path, which: str) -> None:
    """SIGINT or SIGTERM at a seeded random moment of a run's life, its start (the imports,
    MuJoCo's native init) and its exit included: exit 130 or 143 (or the run's own code when
    the signal came after it was over), never a traceback, never killed by the signal, and
    the log finalised or recoverable (or absent, if no tick was written)."""
    import random

    args, life_s = RUNS[which]
    rng = random.Random(f"signals-{which}")
    baseline = None
    for n in range(12):
        log = tmp_path / f"run{n}.mcap"
        sig = rng.choice([signal.SIGINT, signal.SIGTERM])
        delay_s = rng.uniform(0.0, 1.2 * life_s) if n else None  # the first: no signal
        with open(tmp_path / f"err{n}.txt", "w+") as err_file:
            proc = subprocess.Popen(
                [*CLI, "run", *args, "-o", str(log), "-q"],
                stdout=subprocess.DEVNULL,
                stderr=err_file,
                start_new_session=True,
            )
            if delay_s is not None:
                _handlers_installed(proc.pid)
                time.sleep(delay_s)
                with contextlib.suppress(ProcessLookupError):  # it had ended
                    os.killpg(proc.pid, sig)  # Ctrl-C reaches the group: the writer too
            proc.wait(timeout=300)
            deadline = time.monotonic() + 120
            while not _gone(proc.pid):  # a writer finishing the file on its own
                assert time.monotonic() < deadline, "the writer did not end"
                time.sleep(0.05)
            err_file.seek(0)
            err = err_file.read()
        where = f"run {n}, {sig!r} at {delay_s} s: exit {proc.returncode}\n{err}"
        assert "Traceback" not in err, where
        if baseline is None:
            baseline = proc.returncode  # the run's own code (0, or 1 for an unmet claim)
            assert baseline in (0, 1), where
        assert proc.returncode in (baseline, 128 + sig), where
        if log.exists():
            info = log_info(log)
            if not info.finalized:
                assert recover(log, tmp_path / f"recovered{n}.mcap").finalized, where


def test_a_signal_while_the_writer_starts_leaves_a_finalised_empty_log(
    registries, tmp_path, monkeypatch
) -> None:
    """Ctrl-C while the loop waits for its writer process to start (the file begun, no tick
    run): the writer finishes the empty log, and the run says so (not 'not finalised')."""
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build
    from coopgrasp.pipeline.runner import run
    from coopgrasp.recording.process import ProcessRecorder

    log = tmp_path / "run.mcap"
    real = ProcessRecorder._wait_ready

    def interrupted(self) -> None:
        deadline = time.monotonic() + 60
        while not (log.exists() or partial_path(log).exists()):  # the writer began the file
            assert time.monotonic() < deadline
            time.sleep(0.002)
        monkeypatch.setattr(self._conn, "poll", _raise_interrupt)  # the signal, while waiting
        real(self)

    monkeypatch.setattr(ProcessRecorder, "_wait_ready", interrupted)
    loaded = load_experiment(ROOT / "experiments" / "ideal_grasp.yaml", registries, [])
    result = run(build(loaded, registries), log_path=log)
    assert result.status == "interrupted" and result.ticks == 0
    assert result.log_path == log and result.log_finalized
    info = log_info(log)
    assert info.finalized and "experiment.yaml" in info.attachments
    assert not partial_path(log).exists()


def _raise_interrupt(*args) -> bool:
    raise KeyboardInterrupt


def _writer_of(pid: int, timeout_s: float = 60) -> int:
    """The log writer process of the run `pid` (its child running coopgrasp.recording.process)."""
    from pathlib import Path

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for child in Path(f"/proc/{pid}/task/{pid}/children").read_text().split():
            if b"coopgrasp.recording.process" in Path(f"/proc/{child}/cmdline").read_bytes():
                return int(child)
        time.sleep(0.01)
    raise AssertionError("the run started no writer process")


def _stalled_run(log, stderr):
    """A run whose writer is stopped (SIGSTOP) once the log is on disk, and that writer (its
    stderr to a file: the stopped writer holds it open)."""
    proc = subprocess.Popen(
        [*CLI, "run", IDEAL, "-o", str(log), "-q", "--duration", "60"],
        stdout=subprocess.DEVNULL,
        stderr=stderr,
        start_new_session=True,
    )
    writer = _writer_of(proc.pid)
    deadline = time.monotonic() + 120
    while not log.exists():  # the first flush is written (the log under its final name)
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.01)
    os.kill(writer, signal.SIGSTOP)
    time.sleep(0.5)  # the loop now waits for the writer (a simulation does: back-pressure)
    return proc, writer


def _writer_finishes(writer: int, log) -> None:
    """The writer, continued, finishes the log on its own (it had the stop request)."""
    os.kill(writer, signal.SIGCONT)
    deadline = time.monotonic() + 120
    while os.path.exists(f"/proc/{writer}") and time.monotonic() < deadline:
        time.sleep(0.05)
    assert log_info(log).finalized


@pytest.mark.slow
@pytest.mark.parametrize("second", [False, True])
def test_ctrl_c_with_a_stalled_writer_gives_up_on_it_quickly_and_says_where_the_log_is(
    tmp_path, second: bool
) -> None:
    """Ctrl-C while the writer is stalled: the run stops waiting for it within seconds (a
    second Ctrl-C at once), says where the log stands, exits 130 without a traceback; the
    writer, once it can, finishes the file itself."""
    log = tmp_path / "run.mcap"
    with open(tmp_path / "stderr.txt", "w+") as stderr:
        proc, writer = _stalled_run(log, stderr)
        try:
            proc.send_signal(signal.SIGINT)
            if second:
                time.sleep(0.5)  # the run is waiting for its writer to finish the file
                proc.send_signal(signal.SIGINT)
            proc.wait(timeout=60)  # (it used to wait 120 s, then another 120 s)
        finally:
            if proc.poll() is None:
                proc.kill()
            _writer_finishes(writer, log)
        stderr.seek(0)
        err = stderr.read()
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    why = "was interrupted" if second else "did not finish within 3 s"
    assert f"the log writer (process {writer}) {why}: it is left to finish {log}" in err, err
    assert f"coopgrasp log recover {log}" in err, err
