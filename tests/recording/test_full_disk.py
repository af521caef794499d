"""A full disk: every tool that writes ends in a one-line error, and a run whose log cannot fit
does not start. The disk is a real one: a small tmpfs mounted for the test (root only; CI runs
as root), filled up."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from coopgrasp.recording.space import estimated_log_bytes
from tests.conftest import ROOT, error_lines

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")
CLI = [sys.executable, "-m", "coopgrasp.cli"]
HANG_GUARD_S = 300


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [*CLI, *args], capture_output=True, text=True, timeout=HANG_GUARD_S, env=env, cwd=cwd
    )


@pytest.fixture
def small_disk(tmp_path):
    """A 256 kB tmpfs at tmp_path/disk, unmounted afterwards."""
    disk = tmp_path / "disk"
    disk.mkdir()
    res = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)], capture_output=True
    )
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode().strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def _fill(disk: Path, leave: int = 0) -> None:
    """Fill the disk, leaving about `leave` bytes."""
    st = os.statvfs(disk)
    free = st.f_bavail * st.f_frsize
    with open(disk / "filler", "wb") as f, contextlib.suppress(OSError):  # full before the end
        f.write(b"\0" * max(0, free - leave))


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("log") / "a.mcap"
    res = _cli("run", IDEAL, "--duration", "2", "-q", "-o", str(path))
    assert res.returncode == 0, res.stderr
    return path


def _one_line_failure(res: subprocess.CompletedProcess[str], code: int = 1) -> None:
    assert res.returncode == code, res.stderr
    assert "Traceback" not in res.stderr
    lines = error_lines(res.stderr)
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr


def test_recover_report_and_replay_onto_a_full_disk(small_disk, log) -> None:
    _fill(small_disk)
    for args in (
        ["log", "recover", str(log), str(small_disk / "r.mcap")],
        ["report", str(log), "--out", str(small_disk / "report")],
        ["replay", str(log), "--save", str(small_disk / "r.rrd")],
    ):
        res = _cli(*args)
        _one_line_failure(res)
        assert "No space left on device" in res.stderr
    assert not (small_disk / "r.mcap").exists()  # no half-written copy left behind
    assert not (small_disk / "r.rrd").exists()


def test_a_sweep_onto_a_full_disk(small_disk, tmp_path) -> None:
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        f"name: tiny\nbase: {IDEAL}\noverrides: [duration_s=0.2, 'events=[]']\n"
        "axes:\n  - {path: object.stiffness_n_per_m, values: [600, 800, 1000]}\n"
    )
    _fill(small_disk)
    res = _cli("sweep", str(sweep), "-o", str(small_disk / "sw"))
    _one_line_failure(res)
    assert "No space left on device" in res.stderr


@pytest.mark.slow
@pytest.mark.parametrize("leave", [0, 200_000])
def test_a_run_whose_log_cannot_fit_does_not_start(small_disk, leave) -> None:
    """Full, or with less room than the log needs (estimated from the experiment): exit 1
    before the first tick, no log left behind; with recording off the run goes ahead."""
    _fill(small_disk, leave)
    res = _cli("run", IDEAL, "-o", str(small_disk / "run.mcap"), "-q", "--duration", "5")
    _one_line_failure(res)
    assert "the log needs about" in res.stderr and "--no-log" in res.stderr
    assert not (small_disk / "run.mcap").exists()
    res = _cli("run", IDEAL, "-q", "--duration", "5", cwd=small_disk)  # the default name too
    _one_line_failure(res)
    assert not list((small_disk / "logs").glob("*.mcap"))
    res = _cli(
        "run", IDEAL, "-o", str(small_disk / "run.mcap"), "-q", "--duration", "3", "--no-log"
    )
    assert res.returncode == 0, res.stderr


def test_a_run_that_fits_starts(small_disk) -> None:
    """A short run whose estimate fits the free space writes its log there."""
    from coopgrasp.builtins import default_registries
    from coopgrasp.config.load import load_experiment

    exp = load_experiment(IDEAL, default_registries(plugins=False), ["duration_s=0.05"]).model
    assert estimated_log_bytes(exp) < 1.5e6
    res = _cli("run", IDEAL, "-o", str(small_disk / "ok.mcap"), "-q", "--duration", "0.05")
    assert "the log needs" in res.stderr  # 256 kB is less than the 1 MB fixed part: refused
    bigger = small_disk.parent / "big"
    bigger.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(bigger)])
    assert mounted.returncode == 0
    try:
        res = _cli("run", IDEAL, "-o", str(bigger / "ok.mcap"), "-q", "--duration", "0.5")
        assert "the log needs" not in res.stderr
        assert (bigger / "ok.mcap").stat().st_size > 0
    finally:
        subprocess.run(["umount", "-l", str(bigger)], check=False)


def test_the_estimate_covers_the_real_log(log) -> None:
    from coopgrasp.builtins import default_registries
    from coopgrasp.config.load import load_experiment

    exp = load_experiment(IDEAL, default_registries(plugins=False), ["duration_s=2"]).model
    assert log.stat().st_size <= estimated_log_bytes(exp) <= 10 * log.stat().st_size + 2**20
