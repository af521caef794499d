"""Log names: two runs never share a file, and an explicit --out never overwrites a log
unless told to."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from coopgrasp.pipeline.build import default_log_path
from coopgrasp.recording.tools import log_info
from coopgrasp.recording.writer import partial_path
from tests.conftest import ROOT, error_lines

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")
CLI = [sys.executable, "-m", "coopgrasp.cli"]


def _popen(*args: str, cwd: Path) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [*CLI, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=cwd
    )


def test_default_names_never_collide_across_threads(tmp_path) -> None:
    """64 claims in the same few milliseconds: 64 distinct names, each reserved exclusively."""
    paths: list[Path] = []
    lock = threading.Lock()
    start = threading.Barrier(8)

    def claim() -> None:
        start.wait()
        for _ in range(8):
            p = default_log_path("same", tmp_path)
            with lock:
                paths.append(p)

    threads = [threading.Thread(target=claim) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(paths)) == 64
    # each reserved by its .partial; nothing under the final name before the log's first flush
    assert all(partial_path(p).is_file() and not p.exists() for p in paths)
    assert any("-2.mcap" in p.name for p in paths)  # same millisecond: the suffix took over


def test_a_taken_name_and_a_leftover_get_a_suffix(tmp_path, monkeypatch) -> None:
    import time

    monkeypatch.setattr(time, "time", lambda: 1_800_000_000.25)
    first = default_log_path("exp", tmp_path)
    assert first.name == "exp-20270115T080000.250Z.mcap"
    second = default_log_path("exp", tmp_path)
    assert second.name == "exp-20270115T080000.250Z-2.mcap"


@pytest.mark.slow
def test_two_runs_started_together_write_two_logs(tmp_path) -> None:
    """The reproducer: two runs in the same second used to print one path and corrupt it."""
    procs = [_popen("run", IDEAL, "--duration", "1", "-q", cwd=tmp_path) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode in (0, 1), err  # 1 s may be too short to touch: that is exit 1
    logs = sorted((tmp_path / "logs").glob("*.mcap"))
    assert len(logs) == 2
    for log in logs:
        info = log_info(log)
        assert info.finalized and not info.damage and info.messages > 0


def test_out_onto_an_existing_log_needs_force(tmp_path) -> None:
    log = tmp_path / "mine.mcap"
    log.write_bytes(b"precious")
    p = _popen("run", IDEAL, "--duration", "0.2", "-q", "-o", str(log), cwd=tmp_path)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 2 and "exists; pass --force" in err
    assert log.read_bytes() == b"precious"
    p = _popen("run", IDEAL, "--duration", "0.2", "-q", "-o", str(log), "--force", cwd=tmp_path)
    _, err = p.communicate(timeout=300)
    assert "exists" not in err
    assert log_info(log).finalized


def test_out_onto_a_folder_is_a_one_line_error(tmp_path) -> None:
    p = _popen("run", IDEAL, "--duration", "0.2", "-q", "-o", str(tmp_path), cwd=tmp_path)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 2 and len(error_lines(err)) == 1 and "is a folder" in err
