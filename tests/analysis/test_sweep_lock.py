"""One sweep per folder: a second sweep onto a folder in use refuses, naming the first's pid
(two used to run every point twice and could record a finished point as failed)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from coopgrasp.analysis.sweep import LOCK_NAME, SweepLocked, lock_folder
from tests.conftest import ROOT

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")
HANG_GUARD_S = 300  # a hang guard only


def test_a_locked_folder_refuses_a_second_lock_naming_the_pid(tmp_path) -> None:
    fd = lock_folder(tmp_path)
    try:
        with pytest.raises(SweepLocked, match=f"another sweep \\(pid {os.getpid()}\\)"):
            lock_folder(tmp_path)
    finally:
        os.close(fd)
    os.close(lock_folder(tmp_path))  # free again once the first ends


@pytest.mark.slow
def test_a_second_sweep_on_a_folder_in_use_refuses(tmp_path) -> None:
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        f"name: tiny\nbase: {IDEAL}\noverrides: [duration_s=60, 'events=[]']\n"
        "axes:\n  - {path: object.stiffness_n_per_m, values: [600, 650, 700, 750, 800, 850, 900, 1000]}\n"
    )
    out = tmp_path / "sw"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    args = [sys.executable, "-m", "coopgrasp.cli", "sweep", str(sweep), "-o", str(out)]
    first = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    deadline = time.monotonic() + HANG_GUARD_S
    while not ((out / LOCK_NAME).exists() and (out / LOCK_NAME).read_text().strip()):
        assert first.poll() is None and time.monotonic() < deadline, first.stderr.read()
        time.sleep(0.02)
    second = subprocess.run(args, capture_output=True, text=True, env=env, timeout=HANG_GUARD_S)
    _, err = first.communicate(timeout=HANG_GUARD_S)
    assert first.returncode == 0, err
    assert second.returncode == 2, second.stderr
    lines = second.stderr.strip().splitlines()
    assert lines == [
        f"error: {out} is in use by another sweep (pid {first.pid}): wait for it to end, or "
        "give another --out"
    ], second.stderr
    rows = [json.loads(ln) for ln in (out / "points.jsonl").read_text().splitlines()]
    assert sorted(r["point"] for r in rows) == list(range(8))  # each point once
    assert all(r["status"] != "failed" for r in rows), rows
