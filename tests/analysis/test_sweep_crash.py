"""A sweep killed with SIGKILL: its pool workers die with it, no finished point is lost, and a
line cut by the kill is ignored when the sweep is run again."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from coopgrasp.analysis.sweep import (
    SweepConfig,
    done_points,
    drop_partial_line,
    expand,
    run_sweep,
)
from coopgrasp.config.load import validate_doc
from coopgrasp.config.yamldoc import parse_file
from tests.conftest import ROOT

CLI = [sys.executable, "-m", "coopgrasp.cli"]


def _sweep_file(tmp_path: Path, duration_s: float, n: int) -> Path:
    values = ", ".join(str(600 + 50 * i) for i in range(n))
    path = tmp_path / "sweep.yaml"
    path.write_text(
        f"name: crash\nbase: {ROOT}/experiments/ideal_grasp.yaml\n"
        f"overrides: [duration_s={duration_s}, 'events=[]']\n"
        f"axes:\n  - {{path: object.stiffness_n_per_m, values: [{values}]}}\n"
    )
    return path


def _children(pid: int) -> set[int]:
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.add(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has ended; only its exit status waits for a reaper


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


@pytest.mark.slow
def test_sigkill_of_a_sweep_kills_its_workers_and_keeps_finished_points(tmp_path) -> None:
    sweep = _sweep_file(tmp_path, 20, 8)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [*CLI, "sweep", str(sweep), "-j", "2", "-o", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    deadline = time.monotonic() + 240
    workers: set[int] = set()
    while not _lines(out / "points.jsonl") or len(workers) < 2:
        assert time.monotonic() < deadline and proc.poll() is None, "the sweep made no progress"
        workers |= _children(proc.pid)
        time.sleep(0.05)
    workers |= _children(proc.pid)
    proc.kill()
    proc.wait(timeout=30)
    deadline = time.monotonic() + 30  # a hang guard; PR_SET_PDEATHSIG acts at once
    while any(_alive(w) for w in workers):
        assert time.monotonic() < deadline, f"orphaned workers: {[w for w in workers if _alive(w)]}"
        time.sleep(0.05)
    first = _lines(out / "points.jsonl")
    assert first and all(json.loads(line)["status"] for line in first if line.endswith("}"))

    res = subprocess.run(
        [*CLI, "sweep", str(sweep), "-j", "2", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert res.returncode == 0, res.stderr
    final = _lines(out / "points.jsonl")
    rows = [json.loads(line) for line in final]  # every line whole
    assert sorted(r["point"] for r in rows) == list(range(8))  # each point once: none rerun
    kept = [line for line in first if line in final]
    assert len(kept) >= len(first) - 1  # only a line cut by the kill may be gone


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signalled_sweep_ends_its_workers_exits_128_plus_the_signal_and_resumes(
    tmp_path, sig: int
) -> None:
    """SIGTERM to the sweep's process (or Ctrl-C to its group): the workers are terminated
    at once, the sweep exits 143 (130) without a traceback or a "leaked semaphore" warning,
    and running it again completes every point once."""
    sweep = _sweep_file(tmp_path, 20, 8)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [*CLI, "sweep", str(sweep), "-j", "2", "-o", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
    )
    deadline = time.monotonic() + 240
    workers: set[int] = set()
    while not _lines(out / "points.jsonl") or len(workers) < 2:
        assert time.monotonic() < deadline and proc.poll() is None, "the sweep made no progress"
        workers |= _children(proc.pid)
        time.sleep(0.05)
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)  # Ctrl-C: the whole group
    else:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)  # (the points under way run ~20 s each)
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err and "leaked" not in err, err
    deadline = time.monotonic() + 30  # a hang guard (its resource tracker ends after it)
    while any(_alive(w) for w in workers):
        assert time.monotonic() < deadline, f"orphaned workers: {[w for w in workers if _alive(w)]}"
        time.sleep(0.05)
    res = subprocess.run(
        [*CLI, "sweep", str(sweep), "-j", "2", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert res.returncode == 0, res.stderr
    rows = [json.loads(line) for line in _lines(out / "points.jsonl")]
    assert sorted(r["point"] for r in rows) == list(range(8))


def test_a_cut_last_line_is_ignored_and_the_next_row_starts_clean(tmp_path) -> None:
    sweep = validate_doc(parse_file(_sweep_file(tmp_path, 0.3, 4)), SweepConfig)
    out = tmp_path / "out"
    rows = run_sweep(sweep, out)
    assert len(rows) == 4
    lines = _lines(out / "points.jsonl")
    for cut in (1, len(lines[2]) // 2, len(lines[2]) - 1):
        # points 0 and 1 finished; point 2's line was cut by a kill mid-write
        (out / "points.jsonl").write_text(lines[0] + "\n" + lines[1] + "\n" + lines[2][:cut])
        assert set(done_points(out)) == {json.loads(lines[0])["key"], json.loads(lines[1])["key"]}
        rows = run_sweep(sweep, out)
        final = _lines(out / "points.jsonl")
        assert final[:2] == lines[:2]  # the finished points were not rerun
        assert sorted(json.loads(line)["point"] for line in final) == [0, 1, 2, 3]
        assert len(rows) == 4


def test_drop_partial_line_keeps_whole_lines(tmp_path) -> None:
    path = tmp_path / "points.jsonl"
    for text, kept in [
        ("", ""),
        ('{"a": 1}\n', '{"a": 1}\n'),
        ('{"a": 1}\n{"b"', '{"a": 1}\n'),
        ('{"b": 2', ""),
        ('{"a": 1}\n{"b": 2}', '{"a": 1}\n'),  # no newline: not known to be whole
    ]:
        path.write_text(text)
        drop_partial_line(path)
        assert path.read_text() == kept


def test_rows_that_are_not_rows_are_ignored(tmp_path) -> None:
    (tmp_path / "points.jsonl").write_bytes(b'5\n"x"\n{"no_key": 1}\n\xff\xfe\n{"key": "k"}\n')
    assert list(done_points(tmp_path)) == ["k"]


def test_the_worker_writes_its_own_row(tmp_path) -> None:
    """The row reaches points.jsonl from the process that ran the point, before the parent
    hears of it (so a parent killed in between loses nothing)."""
    from coopgrasp.analysis.sweep import run_point

    sweep = validate_doc(parse_file(_sweep_file(tmp_path, 0.2, 1)), SweepConfig)
    (point,) = expand(sweep)
    sink = tmp_path / "points.jsonl"
    row = run_point(str(sweep.base), point, None, str(sink))
    assert json.loads(sink.read_text()) == json.loads(json.dumps(row, default=float))


@pytest.mark.slow
def test_no_worker_outlives_a_killed_parent_in_process(tmp_path) -> None:
    """The initializer on its own: a child that runs it dies when its parent is SIGKILLed."""
    code = (
        "import os, sys, time, multiprocessing as mp\n"
        "from coopgrasp.analysis.sweep import _die_with_parent\n"
        "def work(pid):\n"
        "    _die_with_parent(pid)\n"
        "    time.sleep(600)\n"
        "if __name__ == '__main__':\n"
        "    p = mp.get_context('spawn').Process(target=work, args=(os.getpid(),))\n"
        "    p.start(); print(p.pid, flush=True); time.sleep(600)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    script = tmp_path / "parent.py"
    script.write_text(code)
    proc = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env
    )
    child = int(proc.stdout.readline())
    time.sleep(1.0)  # the child has run its initializer
    assert _alive(child)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    deadline = time.monotonic() + 30
    while _alive(child):
        assert time.monotonic() < deadline, "the child outlived its parent"
        time.sleep(0.05)
