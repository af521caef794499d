"""The writer and the live view run this coopgrasp, never a `coopgrasp/` package that happens
to sit in the current folder (`python -m` would have put the folder first on sys.path)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from coopgrasp.recording.process import child_command
from coopgrasp.recording.scan import is_finalized
from coopgrasp.replay import viewer
from coopgrasp.replay.live import LiveError, LiveSink, LiveView
from tests.conftest import ROOT

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")
HANG_GUARD_S = 180  # a hang guard only


def _decoy(folder: Path) -> Path:
    """A `coopgrasp/` package in `folder` whose import (of it or of any of its modules)
    writes a marker file; returns the marker's path (absent until then)."""
    marker = folder / "decoy-imported"
    pkg = folder / "coopgrasp"
    for sub in (pkg, pkg / "recording", pkg / "replay"):
        sub.mkdir(parents=True)
        (sub / "__init__.py").write_text(f"open({str(marker)!r}, 'a').write(__name__ + '\\n')\n")
    for module in ("recording/process.py", "replay/live.py"):
        (pkg / module).write_text(f"open({str(marker)!r}, 'a').write(__name__ + '\\n')\n")
    return marker


def test_a_recorded_run_does_not_import_a_coopgrasp_folder_in_the_cwd(tmp_path) -> None:
    """`coopgrasp run` (itself started safely, as its console script is) from a folder
    holding another `coopgrasp/`: the writer runs this package's code and the log is whole."""
    marker = _decoy(tmp_path)
    log = tmp_path / "run.mcap"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run(
        [sys.executable, "-P", "-m", "coopgrasp.cli", "run", IDEAL, "--duration", "2", "-q"]
        + ["-o", str(log)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_S,
    )
    assert not marker.exists(), marker.read_text()
    assert res.returncode == 0, res.stderr
    assert is_finalized(log)


def test_the_live_view_does_not_import_a_coopgrasp_folder_in_the_cwd(tmp_path, monkeypatch) -> None:
    """The live-view process, started from such a folder, is this package's: it answers
    (here that nothing listens where it was sent), and the decoy is never imported."""
    marker = _decoy(tmp_path)
    monkeypatch.chdir(tmp_path)
    url = f"rerun+http://127.0.0.1:{viewer.free_port()}/proxy"
    with pytest.raises(LiveError, match="nothing listens"):
        LiveView(LiveSink(kind="connect", name="decoy", url=url))
    assert not marker.exists(), marker.read_text()


def test_pythonpath_still_reaches_the_child(tmp_path) -> None:
    """-P drops only the current folder: a PYTHONPATH entry is still importable in a child
    started with child_command (the way plugins and test worktrees are found)."""
    extra = tmp_path / "extra"
    extra.mkdir()
    (extra / "cg_child_probe.py").write_text("import sys\nprint('probe', sys.argv[1:])\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(extra), str(ROOT)])}
    res = subprocess.run(
        child_command("cg_child_probe", "a", "b"),
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_S,
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "probe ['a', 'b']"
