"""The URDF folders pybullet loads from do not outlive the process (issue 25: a SIGKILL left
/tmp/coopgrasp-urdf-* behind)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

from coopgrasp.backends.pybullet import URDF_DIR_PREFIX, remove_stale_urdf_dirs
from tests.conftest import ROOT

_HOLD = textwrap.dedent(
    """
    import sys
    from coopgrasp.builtins import default_registries
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build
    registries = default_registries(plugins=False)
    runtime = build(load_experiment(sys.argv[1], registries), registries, connect=False)
    print("built", flush=True)
    sys.stdin.readline()  # held open until SIGKILLed
    """
)


def _urdf_dirs(tmp: Path) -> list[Path]:
    return sorted(tmp.glob(f"{URDF_DIR_PREFIX}*"))


def test_a_sigkilled_run_leaves_no_urdf_folder(tmp_path) -> None:
    env = {**os.environ, "TMPDIR": str(tmp_path), "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(ROOT / "experiments" / "stable_grasp.yaml")],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "built"
        assert _urdf_dirs(tmp_path) == []  # the backend is alive, its URDFs already gone
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert _urdf_dirs(tmp_path) == []


def test_folders_of_dead_processes_are_removed_and_live_ones_kept(tmp_path) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f"{URDF_DIR_PREFIX}{dead.pid}-abc"
    live = tmp_path / f"{URDF_DIR_PREFIX}{os.getpid()}-xyz"
    other = tmp_path / f"{URDF_DIR_PREFIX}notapid"
    for folder in (stale, live, other):
        folder.mkdir()
        (folder / "r.urdf").write_text("<robot/>")
    removed = remove_stale_urdf_dirs(tmp_path)
    assert removed == [stale] and not stale.exists()
    assert live.exists() and other.exists()
