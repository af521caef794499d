"""Signals at random moments from a run's start to its exit, to the process or its group:
the log is always finalized, or recoverable with every flushed tick, or absent (nothing
under its final name: a `.partial` at most, which the next run reports)."""

from __future__ import annotations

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
    assert "Traceback" not in err or sig == signal.SIGINT  # Ctrl-C during the imports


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
