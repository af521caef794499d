"""`coopgrasp replay` where the user is: no display, a viewer that cannot start, the web viewer
served from here, a viewer that vanishes mid-replay, and a picture drawn off-screen."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from coopgrasp.replay import viewer
from tests.conftest import logged_run

CHOICES = ("--web", "--save FILE.rrd", "--connect URL")


@pytest.fixture(scope="module")
def stable_log(tmp_path_factory) -> Path:
    """3 s of stable_grasp in pybullet (both robots' URDFs, the block, a push at 2.5 s)."""
    log = tmp_path_factory.mktemp("log") / "stable.mcap"
    return logged_run("stable_grasp.yaml", log, "duration_s=3", "events[1].t_s=2.5")


@pytest.fixture(scope="module")
def quick_log(tmp_path_factory) -> Path:
    """1 s of ideal_grasp (point fingers): enough for what happens before or around a viewer."""
    return logged_run(
        "ideal_grasp.yaml", tmp_path_factory.mktemp("log") / "ideal.mcap", "duration_s=1"
    )


def _cli(*args: str, env: dict[str, str] | None = None, timeout: float = 120.0):
    return subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,  # a hang guard only
        env=env,
    )


def _without_display() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}


def _invoke(*args: str, env: dict[str, str | None] | None = None):
    """The CLI in this process (the environment set for the call only)."""
    from typer.testing import CliRunner

    from coopgrasp.cli import app

    result = CliRunner().invoke(app, list(args), env=env)
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return result


NO_DISPLAY = {"DISPLAY": None, "WAYLAND_DISPLAY": None}


def test_no_display_exits_2_at_once_naming_the_choices(quick_log) -> None:
    result = _invoke("replay", str(quick_log), env=NO_DISPLAY)
    assert result.exit_code == 2, result.output
    assert "neither DISPLAY nor WAYLAND_DISPLAY is set" in result.stderr
    for choice in CHOICES:
        assert choice in result.stderr, choice
    assert result.stdout == ""


def test_no_display_from_the_installed_command_has_no_traceback(quick_log) -> None:
    proc = _cli("replay", str(quick_log), env=_without_display())
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "--web" in proc.stderr


def test_a_viewer_that_cannot_start_is_said_at_once(quick_log) -> None:
    # a display is named but there is no X server behind it (ssh -X without a working server)
    free = next(n for n in range(90, 200) if not Path(f"/tmp/.X11-unix/X{n}").exists())
    result = _invoke("replay", str(quick_log), env={"WAYLAND_DISPLAY": None, "DISPLAY": f":{free}"})
    assert result.exit_code == 2, result.output
    assert "the Rerun viewer exited at start" in result.stderr
    assert "X server" in result.stderr  # the viewer's own reason, in one line
    for choice in CHOICES:
        assert choice in result.stderr, choice


def test_connect_to_nothing_is_one_line(quick_log) -> None:
    port = viewer.free_port()
    result = _invoke("replay", str(quick_log), "--connect", str(port))
    assert result.exit_code == 2
    assert result.stderr.strip() == (
        f"error: nothing listens at rerun+http://127.0.0.1:{port}/proxy: "
        "start a viewer there (`rerun`) first"
    )


def _receiver(port: int, save: Path | None = None) -> subprocess.Popen:
    """A real Rerun gRPC endpoint: a proxy server, or a client saving what it receives."""
    args = ["--serve-grpc", "--port", str(port)] if save is None else ["--save", str(save)]
    return subprocess.Popen(
        [viewer.rerun_executable(), *args, *([] if save is None else ["--connect", str(port)])],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "RERUN_APP_ONLY": "true"},
    )


def _stop(proc: subprocess.Popen, sig: int = signal.SIGTERM) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_a_viewer_that_vanishes_mid_replay_is_one_line(quick_log, monkeypatch) -> None:
    from typer.testing import CliRunner

    import coopgrasp.replay.rerun as replay_rerun
    from coopgrasp.cli import app

    port = viewer.free_port()
    server = _receiver(port)
    try:
        deadline = time.monotonic() + 30
        while not viewer.listening("127.0.0.1", port, 0.2):
            assert time.monotonic() < deadline and server.poll() is None
            time.sleep(0.05)
        real_send = replay_rerun.send

        def send_after_the_viewer_died(rec, data, log):
            server.kill()  # connected, nothing sent yet: the viewer goes away now
            server.wait()
            real_send(rec, data, log)

        monkeypatch.setattr(replay_rerun, "send", send_after_the_viewer_died)
        result = CliRunner().invoke(app, ["replay", str(quick_log), "--connect", str(port)])
    finally:
        _stop(server)
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(
        f"error: the Rerun viewer at rerun+http://127.0.0.1:{port}/proxy went away during the replay"
    )
    assert result.exception is None or isinstance(result.exception, SystemExit)


@pytest.mark.slow
def test_web_serves_the_viewer_page_and_the_stream(stable_log, tmp_path) -> None:
    web_port, grpc_port = viewer.free_port(), viewer.free_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "coopgrasp.cli",
            "replay",
            str(stable_log),
            "--web",
            "--web-port",
            str(web_port),
            "--grpc-port",
            str(grpc_port),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_without_display(),
    )
    receiver = None
    try:
        first = proc.stdout.readline()  # blocks until the servers are up and the log is sent
        assert "serving Rerun's web viewer; open http://localhost:" in first, (
            first + proc.stderr.read() if proc.poll() is not None else first
        )
        page_url = first.split("open ", 1)[1].strip()
        assert page_url.startswith(f"http://localhost:{web_port}/?url=rerun%2Bhttp")
        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=30) as r:
            html = r.read().decode()
            assert r.status == 200
        assert "<html" in html and "web viewer" in html.lower()
        with urllib.request.urlopen(
            f"http://127.0.0.1:{web_port}/re_viewer_bg.wasm", timeout=30
        ) as r:
            assert r.read(4) == b"\0asm"  # the viewer itself, not only a page

        # a second Rerun process reads the served stream and saves it
        got = tmp_path / "received.rrd"
        receiver = subprocess.Popen(
            [
                viewer.rerun_executable(),
                "--connect",
                f"rerun+http://127.0.0.1:{grpc_port}/proxy",
                "--save",
                str(got),
                "--port",
                str(viewer.free_port()),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env={**os.environ, "RERUN_APP_ONLY": "true"},
        )
        deadline, size = time.monotonic() + 60, -1
        while time.monotonic() < deadline:  # until the file stops growing (and is not empty)
            time.sleep(1.0)
            now = got.stat().st_size if got.exists() else 0
            if now > 100_000 and now == size:
                break
            size = now
        _stop(receiver, signal.SIGINT)
        stats = subprocess.run(
            [viewer.rerun_executable(), "rrd", "stats", str(got)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        text = stats.stdout + stats.stderr
        for entity in ("world/object", "plots/force/parallel/measured", "events"):
            assert entity in text, entity
    finally:
        if receiver is not None:
            _stop(receiver)
        _stop(proc, signal.SIGINT)
    assert proc.returncode == 0, proc.stderr.read()
    assert "stopped serving" in proc.stdout.read()
    assert "Traceback" not in proc.stderr.read()


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _robot_and_block_pixels(img: np.ndarray) -> dict[str, int]:
    """Pixels of the replay's colours: robot 1 blue, robot 2 orange, the block off-white."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return {
        "blue robot": int(np.sum((b > r + 60) & (b > g + 20))),
        "orange robot": int(np.sum((r > g + 40) & (g > b + 20))),
        "block": int(np.sum((r > 170) & (g > 170) & (b > 150) & (np.ptp(img, axis=2) < 40))),
    }


def _coloured(img: np.ndarray) -> int:
    """Saturated pixels: plotted lines and markers (the grid, axes and cursor are grey)."""
    return int(np.sum(np.ptp(img, axis=2) > 60))


@pytest.mark.slow
def test_screenshot_shows_both_robots_the_block_and_filled_plots(stable_log, tmp_path) -> None:
    from coopgrasp.replay.rerun import empty_layout
    from coopgrasp.replay.rerun import replay as write_rrd

    png = tmp_path / "replay.png"
    proc = _cli("replay", str(stable_log), "--screenshot", str(png), "--at", "2.5")
    assert proc.returncode == 0, proc.stderr
    picture = _pixels(png.read_bytes())
    assert picture.shape[1] >= 1600 and picture.shape[0] >= 900

    # region by region: each view against the same view of the same layout with no data
    full = write_rrd(stable_log, tmp_path / "full.rrd")
    empty_layout(stable_log, tmp_path / "empty.rrd")
    whole, views = viewer.screenshot(full, at_s=2.5, views=True)
    empty_whole, empty_views = viewer.screenshot(tmp_path / "empty.rrd", views=True)
    assert set(views) == set(empty_views) and len(views) == 6
    scene = _robot_and_block_pixels(_pixels(views["robots and object"]))
    nothing = _robot_and_block_pixels(_pixels(empty_views["robots and object"]))
    area = (
        _pixels(views["robots and object"]).shape[0] * _pixels(views["robots and object"]).shape[1]
    )
    for part, count in scene.items():
        assert count > 0.002 * area, (part, scene)
        assert nothing[part] < 0.0002 * area, (part, nothing)
    for name in views:
        if name in ("robots and object", "events"):
            continue
        drawn, blank = _pixels(views[name]), _pixels(empty_views[name])
        assert _coloured(drawn) > 0.005 * drawn[..., 0].size, name
        assert _coloured(blank) < 0.0005 * blank[..., 0].size, name
    # the events table holds rows: far more bright text than the empty table
    ev, ev0 = _pixels(views["events"]), _pixels(empty_views["events"])
    assert np.sum(ev.max(axis=2) > 150) > 3 * max(np.sum(ev0.max(axis=2) > 150), 50)
    # and the CLI's picture is the same layout with the same content drawn (not an empty one)
    assert _robot_and_block_pixels(picture)["block"] > 0.001 * picture[..., 0].size
    assert _coloured(picture) > 2 * _coloured(_pixels(empty_whole))


@pytest.mark.slow
def test_a_screenshot_past_the_end_says_it_shows_the_end(stable_log, tmp_path) -> None:
    png = tmp_path / "late.png"
    proc = _cli("replay", str(stable_log), "--screenshot", str(png), "--at", "100")
    assert proc.returncode == 0, proc.stderr
    assert "warning: --at 100 s is past the end of the recording (" in proc.stderr
    assert "the picture shows its end" in proc.stderr and png.stat().st_size > 0


@pytest.mark.slow
def test_with_a_display_the_native_viewer_starts_and_shows_the_log(
    stable_log, x_display, monkeypatch
) -> None:
    from rerun.experimental import ViewerClient

    monkeypatch.setenv("DISPLAY", x_display)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert viewer.no_display() is None
    port = viewer.free_port()  # not 9876: another viewer on this machine must not be reused
    proc = viewer.start_viewer(port, timeout_s=60)
    assert proc is not None
    try:
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        viewer.send_to_viewer(stable_log, url, proc)
        client = ViewerClient.connect(url)
        deadline = time.monotonic() + 30
        while True:
            state = client.get_state()
            lines = [t for r in state.recordings for t in r.timelines if t.name == "time"]
            if lines and lines[0].end:
                break
            assert time.monotonic() < deadline, state
            time.sleep(0.2)
        assert lines[0].end == 2_999_000_000  # the whole log arrived
        assert {v.name for v in state.views} >= {"robots and object", "forces vs F_r (N)"}
        assert all(not v.reports for v in state.views), [v.reports for v in state.views]
        assert proc.poll() is None  # the viewer stays up after the log is sent
    finally:
        proc.terminate()
        proc.wait(timeout=20)
