"""Progress where no terminal draws a bar (a CI log, a pipe): plain lines, and the end."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from coopgrasp.api import plain_progress

ROOT = Path(__file__).resolve().parents[1]


def test_plain_progress_writes_at_its_period_and_once_at_the_end() -> None:
    lines: list[str] = []
    every = plain_progress(lambda d, t, w: f"{d}/{t}", lines.append, period_s=0.0)
    for done in (1, 2, 3, 3, 3):
        every(done, 3)
    assert lines == ["1/3", "2/3", "3/3"]  # the end once, however often it is reported
    lines.clear()
    rarely = plain_progress(lambda d, t, w: f"{d}/{t}", lines.append, period_s=3600.0)
    for done in range(1, 11):
        rarely(done, 10)
    assert lines == ["10/10"]


def test_a_run_into_a_pipe_prints_progress_lines() -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            "from coopgrasp.cli import main; main()",
            "run",
            str(ROOT / "experiments" / "ideal_grasp.yaml"),
            "--duration",
            "1",
            "--no-log",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode in (0, 1), out.stderr
    assert "ideal_grasp: 1.0 / 1.0 s simulated (100 %)" in out.stderr


def test_a_robot_that_runs_the_python_path_says_why() -> None:
    from coopgrasp import native

    if not native.available():
        import pytest

        pytest.skip("no native build: every robot runs the Python path")
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            "from coopgrasp.cli import main; main()",
            "run",
            str(ROOT / "experiments" / "stable_grasp_vertical.yaml"),
            "--duration",
            "0.01",
            "--no-log",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "runs the Python control path (joint_pid with gravity_compensation)" in out.stderr
