"""`coopgrasp run --web / --connect`: the run streamed to Rerun while it happens."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest

from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.recording.reader import read_log
from coopgrasp.replay import viewer
from coopgrasp.replay.live import EventTail
from tests.conftest import ROOT

IDEAL = ROOT / "experiments/ideal_grasp.yaml"


def test_event_tail_reads_a_growing_log_record_by_record(tmp_path) -> None:
    registries = default_registries(plugins=False)
    loaded = load_experiment(
        ROOT / "experiments/ideal_grasp.yaml",
        registries,
        ["duration_s=2", "events[0].t_s=1.0", "recording.flush_period_s=0.1"],
    )
    log = tmp_path / "full.mcap"
    assert run(build(loaded, registries), log_path=log).status == "completed"
    expected = [(e.t_s, e.name) for e in read_log(log).events]
    assert [n for _, n in expected][:2] == ["push_object.start", "push_object.end"]
    data = log.read_bytes()
    growing = tmp_path / "growing.mcap"
    tail = EventTail(growing)
    got = []
    for cut in (len(data) // 3, len(data) // 3 + 7, 2 * len(data) // 3, len(data)):  # mid-record
        growing.write_bytes(data[:cut])
        got += [(e.t_s, e.name) for e in tail.poll()]
    assert got == expected
    from mcap.reader import make_reader

    with open(log, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    # only the chunks with the channel records and with the events are decompressed
    assert len(chunks) >= 10 and tail.chunks_read <= 4, (len(chunks), tail.chunks_read)


def _receiver(grpc_port: int, save: Path) -> subprocess.Popen:
    """A second Rerun process, headless: reads the served stream and saves what it gets."""
    return subprocess.Popen(
        [
            viewer.rerun_executable(),
            "--connect",
            f"rerun+http://127.0.0.1:{grpc_port}/proxy",
            "--save",
            str(save),
            "--port",
            str(viewer.free_port()),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "RERUN_APP_ONLY": "true"},
    )


def _stats(rrd: Path) -> dict[str, int]:
    out = subprocess.run(
        [viewer.rerun_executable(), "rrd", "stats", str(rrd)],
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    counts = {}
    for line in out.splitlines():
        if line.startswith("/") and ": " in line:
            entity, n = line.rsplit(": ", 1)
            if n.strip().isdigit():
                counts[entity] = int(n)
    return counts


@pytest.mark.slow
def test_web_serves_a_live_view_that_a_client_receives_during_the_run(tmp_path) -> None:
    web_port, grpc_port = viewer.free_port(), viewer.free_port()
    log = tmp_path / "live.mcap"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "coopgrasp.cli",
            "run",
            str(ROOT / "experiments/stable_grasp.yaml"),
            # the Python control path, whole: the compiled one ends a run before a client
            # on this machine has seen much of it (a live view is for runs that take time)
            "--duration",
            "40",
            "--no-native",
            "-q",
            "-o",
            str(log),
            "--view",  # with --web: the view served to a browser (no display here)
            "--web",
            "--web-port",
            str(web_port),
            "--grpc-port",
            str(grpc_port),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")},
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, "")))
    reader.start()
    received = tmp_path / "received.rrd"
    receiver = None
    try:
        deadline = time.monotonic() + 600  # a hang guard only: a busy machine is slow
        while not any("live view: open http://localhost:" in ln for ln in lines):
            assert proc.poll() is None, "".join(lines)
            assert time.monotonic() < deadline, "".join(lines)
            time.sleep(0.1)
        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=30) as r:
            assert r.status == 200 and "<html" in r.read().decode()
        receiver = _receiver(grpc_port, received)
        # wait until the client has received a good part of the run, the run still going
        while not (received.exists() and received.stat().st_size > 400_000):
            assert time.monotonic() < deadline and proc.poll() is None, "".join(lines)
            time.sleep(0.2)
        during = proc.poll() is None and not any("the run is over" in ln for ln in lines)
        receiver.send_signal(signal.SIGINT)  # the client stops: what it has is from the run
        receiver.wait(timeout=30)
        assert during, "the client got its data only after the run"
        shutil.copy(received, tmp_path / "snapshot.rrd")
        counts = _stats(tmp_path / "snapshot.rrd")
        for entity in (
            "/plots/force/parallel/measured",
            "/plots/force/serial/reference",
            "/plots/position/serial/X_c",
            "/world/object",
        ):
            assert counts.get(entity, 0) >= 2, (entity, counts)  # several batches: streamed
        assert any(e.startswith("/world/parallel_base_link/") for e in counts)  # robot links
        while not any("the run is over; still serving" in ln for ln in lines):
            assert time.monotonic() < deadline and proc.poll() is None, "".join(lines)
            time.sleep(0.2)
    finally:
        if receiver is not None and receiver.poll() is None:
            receiver.kill()
            receiver.wait()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        reader.join(timeout=10)
    assert proc.returncode == 0, "".join(lines)
    assert "Traceback" not in "".join(lines)
    assert read_log(log).count == 40_000  # the log is complete too (40 s at 1 kHz)


def test_view_without_a_display_says_so_before_running(tmp_path) -> None:
    from typer.testing import CliRunner

    from coopgrasp.cli import app

    result = CliRunner().invoke(
        app,
        [
            "run",
            str(ROOT / "experiments/ideal_grasp.yaml"),
            "--view",
            "-o",
            str(tmp_path / "x.mcap"),
        ],
        env={"DISPLAY": None, "WAYLAND_DISPLAY": None},
    )
    assert result.exit_code == 2
    assert "--view cannot open a window here" in result.stderr and "--web" in result.stderr
    assert not (tmp_path / "x.mcap").exists()  # nothing ran


def test_connect_to_nothing_fails_before_running(tmp_path) -> None:
    from typer.testing import CliRunner

    from coopgrasp.cli import app

    port = viewer.free_port()
    result = CliRunner().invoke(
        app,
        [
            "run",
            str(ROOT / "experiments/ideal_grasp.yaml"),
            "--connect",
            str(port),
            "-o",
            str(tmp_path / "x.mcap"),
        ],
    )
    assert result.exit_code == 2, result.output
    assert f"nothing listens at rerun+http://127.0.0.1:{port}/proxy" in result.stderr
    assert result.stderr.count("\n") == 1


def _kill_viewer_on(port: int) -> None:
    """End the viewer `run --view` started (detached, as for a user) and left listening."""
    import psutil

    for p in psutil.process_iter():
        try:
            if any(
                c.laddr and c.laddr.port == port and c.status == psutil.CONN_LISTEN
                for c in p.net_connections(kind="tcp")
            ):
                p.terminate()
                p.wait(timeout=20)
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue


@pytest.mark.slow
def test_view_streams_the_run_to_a_native_viewer_on_a_display(x_display) -> None:
    from rerun.experimental import ViewerClient

    port = viewer.free_port()  # not 9876: another viewer on this machine must not be reused
    env = {**os.environ, "DISPLAY": x_display}
    env.pop("WAYLAND_DISPLAY", None)
    try:
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "coopgrasp.cli",
                "run",
                str(ROOT / "experiments/ideal_grasp.yaml"),
                "--duration",
                "5",
                "-q",
                "--no-log",
                "--view",
                "--grpc-port",
                str(port),
            ],
            capture_output=True,
            text=True,
            timeout=300,
            env=env,
        )
        assert proc.returncode == 0, proc.stderr
        assert f"live view: streaming to the Rerun viewer on port {port}" in proc.stderr
        client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
        deadline = time.monotonic() + 120  # a hang guard: the viewer ingests at its own pace
        while True:  # the viewer, left running for the user, holds the whole run
            state = client.get_state()
            ends = [t.end for r in state.recordings for t in r.timelines if t.name == "time"]
            if ends and ends[0] == 4_999_000_000:
                break
            assert time.monotonic() < deadline, state
            time.sleep(0.2)
        assert {v.name for v in state.views} >= {"robots and object", "forces vs F_r (N)"}
    finally:
        _kill_viewer_on(port)


def test_web_and_connect_together_are_refused_before_running(tmp_path) -> None:
    from typer.testing import CliRunner

    from coopgrasp.cli import app

    result = CliRunner().invoke(
        app,
        ["run", str(IDEAL), "--web", "--connect", "9876", "-o", str(tmp_path / "x.mcap")],
    )
    assert result.exit_code == 2, result.output
    assert "give one of --web, --connect, not both" in result.stderr
    assert not (tmp_path / "x.mcap").exists()


@pytest.mark.slow
def test_ctrl_c_of_a_web_run_keeps_the_log_and_ends_the_live_view(tmp_path) -> None:
    import psutil

    log = tmp_path / "cut.mcap"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "coopgrasp.cli",
            "run",
            str(IDEAL),
            "--duration",
            "100",
            "--no-native",  # long enough to be cut while it runs
            "-q",
            "-o",
            str(log),
            "--set",
            "recording.flush_period_s=0.1",
            "--web",
            "--web-port",
            str(viewer.free_port()),
            "--grpc-port",
            str(viewer.free_port()),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a shell's foreground job
        env={k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")},
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, "")))
    reader.start()
    children: list = []
    try:
        deadline = time.monotonic() + 300  # a hang guard only
        while not (any("live view: open http://" in ln for ln in lines) and log.exists()):
            assert proc.poll() is None and time.monotonic() < deadline, "".join(lines)
            time.sleep(0.1)
        size = log.stat().st_size
        while log.stat().st_size <= size:  # the loop is running: its flushes reach the file
            assert proc.poll() is None and time.monotonic() < deadline, "".join(lines)
            time.sleep(0.1)
        children = psutil.Process(proc.pid).children(recursive=True)  # writer, live view
        assert len(children) >= 2, children
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in the terminal: the foreground group
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        reader.join(timeout=10)
    err = "".join(lines)
    assert proc.returncode == 130, err
    assert "interrupted (signal 2)" in err and "the log is finalised" in err
    assert "still serving" not in err and "Traceback" not in err
    data = read_log(log)
    assert 0 < data.count < 100_000  # cut while it ran, every flushed row readable
    gone, alive = psutil.wait_procs(children, timeout=30)
    assert not alive, alive  # the live-view process (and the writer) ended with the run
