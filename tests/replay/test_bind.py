"""Every server the replay and the live view start listens on 127.0.0.1 unless `--bind` says
otherwise (Rerun's own default is every interface): the sockets are read from the kernel's
table (psutil), not from what the command prints."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest

from coopgrasp.replay import viewer
from tests.conftest import ROOT, logged_run

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")
HANG_GUARD_S = 300  # a hang guard only


@pytest.fixture(scope="module")
def quick_log(tmp_path_factory) -> Path:
    """1 s of ideal_grasp: something to serve."""
    return logged_run(
        "ideal_grasp.yaml", tmp_path_factory.mktemp("log") / "ideal.mcap", "duration_s=1"
    )


def _listening(ports: set[int]) -> dict[int, set[str]]:
    """The local addresses listening on each of `ports` (TCP, IPv4 and IPv6)."""
    out: dict[int, set[str]] = {p: set() for p in ports}
    for c in psutil.net_connections(kind="tcp"):
        if c.status == psutil.CONN_LISTEN and c.laddr and c.laddr.port in ports:
            out[c.laddr.port].add(c.laddr.ip)
    return out


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    return {**env, "PYTHONPATH": str(ROOT)}


class Served:
    """A `coopgrasp` command that serves until SIGINT; its output lines collected."""

    def __init__(self, *args: str, ready: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "coopgrasp.cli", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=_env(),
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(
            target=lambda: self.lines.extend(iter(self.proc.stdout.readline, ""))
        )
        self._reader.start()
        deadline = time.monotonic() + HANG_GUARD_S
        while not any(ready in ln for ln in self.lines):
            assert self.proc.poll() is None, self.text
            assert time.monotonic() < deadline, self.text
            time.sleep(0.1)

    @property
    def text(self) -> str:
        return "".join(self.lines)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._reader.join(timeout=10)
        return self.proc.returncode


def _serve_replay(log: Path, *extra: str) -> tuple[Served, int, int]:
    web, grpc = viewer.free_port(), viewer.free_port()
    args = ["replay", str(log), "--web", "--web-port", str(web), "--grpc-port", str(grpc)]
    return Served(*args, *extra, ready="Ctrl-C stops serving"), web, grpc


@pytest.mark.slow
def test_replay_web_listens_on_loopback_only_by_default(quick_log) -> None:
    served, web, grpc = _serve_replay(quick_log)
    try:
        where = _listening({web, grpc})
        hint = served.text
    finally:
        code = served.stop()
    assert where == {web: {"127.0.0.1"}, grpc: {"127.0.0.1"}}, where
    assert f"ssh -L {web}:127.0.0.1:{web} -L {grpc}:127.0.0.1:{grpc}" in hint, hint
    assert code == 0, served.text
    assert _listening({web, grpc}) == {web: set(), grpc: set()}  # nothing left serving


@pytest.mark.slow
def test_replay_web_bind_chooses_the_address(quick_log) -> None:
    served, web, grpc = _serve_replay(quick_log, "--bind", "0.0.0.0")
    try:
        where = _listening({web, grpc})
    finally:
        code = served.stop()
    assert where == {web: {"0.0.0.0"}, grpc: {"0.0.0.0"}}, where
    assert "listening on every interface" in served.text, served.text
    assert code == 0, served.text


@pytest.mark.slow
def test_run_web_listens_on_loopback_only_by_default(tmp_path) -> None:
    """The live view's servers (the web page and the gRPC stream), while the run is served."""
    web, grpc = viewer.free_port(), viewer.free_port()
    served = Served(
        "run",
        IDEAL,
        "--duration",
        "2",
        "-q",
        "-o",
        str(tmp_path / "live.mcap"),
        "--web",
        "--web-port",
        str(web),
        "--grpc-port",
        str(grpc),
        ready="still serving",
    )
    try:
        where = _listening({web, grpc})
        children = psutil.Process(served.proc.pid).children(recursive=True)
    finally:
        code = served.stop()
    assert where == {web: {"127.0.0.1"}, grpc: {"127.0.0.1"}}, where
    assert f"ssh -L {web}:127.0.0.1:{web}" in served.text, served.text
    assert code == 0, served.text
    _, alive = psutil.wait_procs(children, timeout=30)
    assert not alive, alive  # the web page's server ended with the live view


@pytest.mark.slow
def test_the_native_viewer_we_start_listens_on_loopback(x_display, monkeypatch) -> None:
    monkeypatch.setenv("DISPLAY", x_display)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    port = viewer.free_port()
    proc = viewer.start_viewer(port, timeout_s=60)
    assert proc is not None
    try:
        assert _listening({port}) == {port: {"127.0.0.1"}}
    finally:
        viewer.stop_process(proc, timeout_s=20)


@pytest.mark.slow
def test_a_page_server_dies_with_the_process_that_started_it(tmp_path) -> None:
    """The web viewer's HTTP server is a child process: killed with its parent (SIGKILL
    included), it goes too, so nothing keeps listening after the command."""
    port = viewer.free_port()
    script = (
        "import sys, time\n"
        "from coopgrasp.replay import viewer\n"
        f"p = viewer.start_web_viewer('127.0.0.1', {port}, 'rerun+http://localhost:1/proxy')\n"
        "print(p.pid, flush=True)\n"
        "time.sleep(600)\n"
    )
    parent = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env=_env()
    )
    try:
        child = psutil.Process(int(parent.stdout.readline()))
        assert _listening({port}) == {port: {"127.0.0.1"}}
    finally:
        parent.kill()
        parent.wait()
    child.wait(timeout=30)
    assert _listening({port}) == {port: set()}


@pytest.mark.parametrize("command", ["replay", "run"])
def test_a_bind_that_is_not_an_address_is_one_line_exit_2(quick_log, command) -> None:
    from typer.testing import CliRunner

    from coopgrasp.cli import app

    target = str(quick_log) if command == "replay" else IDEAL
    result = CliRunner().invoke(app, [command, target, "--web", "--bind", "every-interface"])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "--bind 'every-interface' is not an IP address" in lines[0]
