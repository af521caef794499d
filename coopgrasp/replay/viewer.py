"""Where a replay goes: the native Rerun viewer started here, a viewer already running elsewhere
(`--connect`), Rerun's web viewer served from this machine (`--web`), or a picture of the viewer
drawn off-screen (`--screenshot`). Writing an .rrd file is `replay.rerun.replay`.

The native viewer is started as our own child process so that a viewer that cannot start (no
display, no GL over `ssh -X`) is seen at once from its exit, instead of waiting for it to bind a
port; and a viewer that goes away during the replay is reported as a `ViewerGone`, never as a
traceback from the SDK's flush.
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote, urlsplit

DEFAULT_GRPC_PORT = 9876  # Rerun's own default: a viewer started elsewhere listens here
DEFAULT_WEB_PORT = 9090  # Rerun's default port of the web viewer's HTTP server
# Where every server started here listens unless `--bind` says otherwise: this machine only
# (Rerun's own default is every interface; from elsewhere, an ssh tunnel reaches loopback)
DEFAULT_BIND = "127.0.0.1"
WEB_START_TIMEOUT_S = 30.0  # the web viewer's HTTP server must listen by then
TIMELINE = "time"  # the replay's timeline (replay/rerun.py)
# The SDK logs connection trouble from Rust straight to stderr, many lines per failure; we report
# each failure in one line of our own instead (a user's own RUST_LOG wins).
QUIET_RUST_LOG = "warn,re_grpc_client=off,re_sdk=off,re_log_encoding=off"


class ViewerError(Exception):
    """The viewer cannot be started or reached; the message says why."""


class ViewerGone(Exception):
    """The viewer went away while the log was being sent."""


def quiet_sdk_logs() -> None:
    """Silence the SDK's Rust connection logs unless the user set RUST_LOG (before rerun loads)."""
    os.environ.setdefault("RUST_LOG", QUIET_RUST_LOG)


def rerun_executable() -> str:
    """The `rerun` binary that comes with rerun-sdk (RERUN_CLI_PATH overrides it)."""
    if "RERUN_CLI_PATH" in os.environ:
        return os.environ["RERUN_CLI_PATH"]
    import rerun_cli

    return str(Path(rerun_cli.__file__).with_name("rerun"))


def no_display(env: Mapping[str, str] = os.environ) -> str | None:
    """Why a native window cannot open here (None: a display is set)."""
    if sys.platform.startswith("linux") and not (env.get("DISPLAY") or env.get("WAYLAND_DISPLAY")):
        return "neither DISPLAY nor WAYLAND_DISPLAY is set (no display, e.g. an ssh session)"
    return None


def proxy_url(target: str) -> tuple[str, str, int]:
    """(URL, host, port) of a viewer given as a port, host:port or rerun+http://host:port/proxy."""
    text = target.strip()
    if text.isdigit():
        text = f"127.0.0.1:{text}"
    if "://" not in text:
        text = f"rerun+http://{text}/proxy"
    parts = urlsplit(text)
    if parts.scheme not in ("rerun", "rerun+http", "rerun+https") or parts.path != "/proxy":
        raise ViewerError(
            f"{target!r} is not a viewer URL: give rerun+http://HOST:PORT/proxy, HOST:PORT or PORT"
        )
    if parts.port is None:
        default = 443 if parts.scheme == "rerun+https" else DEFAULT_GRPC_PORT
        return text, parts.hostname or "127.0.0.1", default
    return text, parts.hostname or "127.0.0.1", parts.port


def listening(host: str, port: int, timeout_s: float = 1.0) -> bool:
    """Whether something accepts TCP connections at host:port."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def bind_address(text: str) -> str:
    """The IP address a server is to listen on (`--bind`), normalised; ViewerError if `text`
    is not an IP address."""
    import ipaddress

    try:
        return str(ipaddress.ip_address(text.strip()))
    except ValueError:
        raise ViewerError(
            f"--bind {text!r} is not an IP address: give 127.0.0.1 (this machine only, the "
            "default), 0.0.0.0 (every interface) or one of this machine's addresses"
        ) from None


def _ip(bind: str) -> Any:
    import ipaddress

    return ipaddress.ip_address(bind)


def local_host(bind: str) -> str:
    """The address at which this machine reaches a server bound to `bind`."""
    ip = _ip(bind)
    if ip.is_unspecified:
        return "127.0.0.1" if ip.version == 4 else "::1"
    return bind


def url_host(bind: str) -> str:
    """The host to put in a URL of a server bound to `bind`: localhost when it listens on
    loopback or every interface (a browser here, or at the end of an ssh tunnel), else the
    address itself (brackets for IPv6)."""
    ip = _ip(bind)
    if ip.is_loopback or ip.is_unspecified:
        return "localhost"
    return f"[{bind}]" if ip.version == 6 else bind


def reach_hint(bind: str, web_port: int, grpc_port: int) -> str:
    """How to open the web viewer served on `bind` from another machine (one line)."""
    ip = _ip(bind)
    if ip.is_loopback:
        host = local_host(bind)
        return (
            f"from another machine: ssh -L {web_port}:{host}:{web_port} "
            f"-L {grpc_port}:{host}:{grpc_port} THIS_HOST, then open the URL there"
        )
    if ip.is_unspecified:
        return (
            f"listening on every interface (--bind {bind}): from another machine, open the URL "
            "with this machine's address in place of localhost (twice)"
        )
    return f"listening on {bind} only (--bind): open the URL from a machine that reaches it"


def port_free(port: int, bind: str = DEFAULT_BIND) -> bool:
    """Whether this machine can listen on `port` at address `bind`."""
    family = socket.AF_INET6 if _ip(bind).version == 6 else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind((bind, port))
        except OSError:
            return False
    return True


def check_ports(bind: str, web_port: int, grpc_port: int) -> None:
    """ViewerError naming the option when a port of `--web` is taken at `bind`."""
    if web_port == grpc_port:
        raise ViewerError(f"--web-port and --grpc-port are both {web_port}: give two ports")
    for port, option in ((web_port, "--web-port"), (grpc_port, "--grpc-port")):
        if not port_free(port, bind):
            raise ViewerError(f"port {port} is taken: pick another with {option} PORT")


def serve_grpc(rec: Any, bind: str, grpc_port: int) -> str:
    """Serve the recording stream `rec` over gRPC from this process, listening on
    `bind`:`grpc_port` (the SDK's `serve_grpc` always listens on every interface); returns the
    URL a viewer connects to."""
    import rerun as rr

    rec.set_sinks(rr.GrpcServerSink(bind, grpc_port, server_memory_limit="2GiB"))
    return f"rerun+http://{url_host(bind)}:{grpc_port}/proxy"


# The web viewer's page is served by Rerun's own executable (`rerun --serve-web --bind`: the
# SDK's serve_web_viewer listens on every interface), showing the gRPC URL it is given (and
# then hosting no gRPC server of its own); it is to end with the process that started it,
# even a killed one: this wrapper asks Linux for SIGTERM at its parent's death, then becomes
# the executable.
_WEB_BOOT = (
    "import ctypes, os, signal, sys\n"
    "if sys.platform.startswith('linux'):\n"
    "    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG\n"
    "    if os.getppid() != int(sys.argv[1]): sys.exit(0)  # the parent is gone already\n"
    "os.execv(sys.argv[2], sys.argv[2:])\n"
)


def start_web_viewer(bind: str, web_port: int, grpc_url: str) -> subprocess.Popen:
    """Serve Rerun's web viewer (HTTP) on `bind`:`web_port` from a child process that ends
    with this one, its page reading `grpc_url`; returns once it listens (ViewerError if it
    cannot: its own message)."""
    err = Path(tempfile.mkstemp(prefix="coopgrasp-web-", suffix=".log")[1])
    command = [rerun_executable(), "--serve-web", "--bind", bind, "--web-viewer-port"]
    with open(err, "wb") as sink:
        proc = subprocess.Popen(
            [sys.executable, "-P", "-c", _WEB_BOOT, str(os.getpid()), *command]
            + [str(web_port), grpc_url],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=sink,
            env={**os.environ, "RERUN_APP_ONLY": "true"},
        )
    try:
        deadline = time.monotonic() + WEB_START_TIMEOUT_S
        while not listening(local_host(bind), web_port, 0.5):
            if proc.poll() is not None:
                raise ViewerError(f"the web viewer did not start: {_tail(err)}")
            if time.monotonic() > deadline:
                stop_process(proc)
                raise ViewerError(
                    f"the web viewer did not listen on port {web_port} within "
                    f"{WEB_START_TIMEOUT_S:.0f} s"
                )
            time.sleep(0.05)
    finally:
        err.unlink(missing_ok=True)
    return proc


def stop_process(proc: subprocess.Popen | None, timeout_s: float = 5.0) -> None:
    """End a child process of ours: SIGTERM, then SIGKILL after `timeout_s`."""
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def free_port() -> int:
    """A TCP port nobody listens on now (loopback)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _tail(path: Path, n: int = 400) -> str:
    """The last meaningful line of a viewer's stderr (ANSI colours removed), at most n chars."""
    import re

    text = re.sub(r"\x1b\[[0-9;]*m", "", path.read_text(errors="replace"))
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    interesting = [ln for ln in lines if "ERROR" in ln or "panic" in ln.lower() or "rror" in ln]
    line = (interesting or lines or ["(no output)"])[-1]
    line = re.sub(r" at /\S+:\d+(:\d+)?:?", ":", line)  # the Rust source location of the error
    return line[-n:]


def _wait_for_viewer(proc: subprocess.Popen, url: str, err: Path, timeout_s: float) -> Any:
    """A ViewerClient once the viewer's UI answers; ViewerError as soon as the process exits."""
    from rerun.experimental import ViewerClient

    deadline = time.monotonic() + timeout_s
    host, port = proxy_url(url)[1:]
    while time.monotonic() < deadline:
        code = proc.poll()
        if code is not None:
            raise ViewerError(f"the Rerun viewer exited at start (code {code}): {_tail(err)}")
        if listening(host, port, 0.2):
            try:
                client = ViewerClient.connect(url)
                client.get_state()  # answered by the UI loop: the window (or harness) is up
                return client
            except Exception:  # noqa: BLE001 - not up yet, or crashing: the poll above tells
                pass
        time.sleep(0.1)
    proc.kill()
    proc.wait()
    raise ViewerError(f"the Rerun viewer did not come up within {timeout_s:.0f} s: {_tail(err)}")


def start_viewer(
    port: int = DEFAULT_GRPC_PORT, timeout_s: float = 30.0, bind: str = DEFAULT_BIND
) -> subprocess.Popen | None:
    """Start the native viewer (detached: it outlives the command) listening on `bind`:`port`,
    and wait until its window is up. Returns None if a viewer already listens there (it is
    reused)."""
    if listening("127.0.0.1", port, 0.5):
        return None
    err = Path(tempfile.mkstemp(prefix="coopgrasp-viewer-", suffix=".log")[1])
    with open(err, "wb") as sink:
        proc = subprocess.Popen(
            [rerun_executable(), "--port", str(port), "--bind", bind, "--expect-data-soon"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=sink,
            start_new_session=True,  # Ctrl-C in this terminal does not close the viewer
            env={**os.environ, "RERUN_APP_ONLY": "true"},
        )
    try:
        _wait_for_viewer(proc, f"rerun+http://127.0.0.1:{port}/proxy", err, timeout_s)
    finally:
        err.unlink(missing_ok=True)  # the viewer keeps writing to its open file, unnamed
    return proc


def send_to_viewer(log: Path, url: str, proc: subprocess.Popen | None = None) -> None:
    """Send a log to the viewer at `url` (started by us as `proc`, or running elsewhere).
    ViewerGone if it stops answering before everything has been sent."""
    from coopgrasp.replay.rerun import open_stream, send

    _, host, port = proxy_url(url)

    def gone(why: str) -> ViewerGone:
        return ViewerGone(f"the Rerun viewer at {url} went away during the replay ({why})")

    rec, data = open_stream(log)  # read the log first: the connection is only held to send
    if not listening(host, port, 2.0):
        raise ViewerError(f"nothing listens at {url}: start a viewer there (`rerun`) first")
    try:
        rec.connect_grpc(url)
        send(rec, data, log)
        rec.flush(timeout_sec=20.0)
    except RuntimeError as exc:  # the SDK's flush: "gRPC has been unable to connect ..."
        raise gone(str(exc).splitlines()[0]) from None
    finally:
        with contextlib.suppress(RuntimeError):
            rec.disconnect()
    if proc is not None and proc.poll() is not None:
        raise gone(f"it exited with code {proc.returncode}")
    if not listening(host, port, 2.0):
        raise gone("it no longer accepts connections")


@dataclass
class WebServer:
    """Rerun's web viewer (HTTP, a child process) and the gRPC server it reads the replay from
    (this process), both listening on `bind`: they stop with this process (`close` sooner)."""

    page_url: str  # open this in a browser
    grpc_url: str  # what the page connects to (a native viewer can connect here too)
    web_port: int
    grpc_port: int
    recording: Any  # the stream holding the server (kept alive)
    page_server: subprocess.Popen | None = None  # the web viewer's HTTP server
    bind: str = DEFAULT_BIND

    def close(self) -> None:
        """Stop serving the page (the gRPC server goes with the recording stream)."""
        stop_process(self.page_server)


def web_page(bind: str, web_port: int, grpc_url: str) -> str:
    """The web viewer's URL, its page reading `grpc_url`."""
    return f"http://{url_host(bind)}:{web_port}/?url={quote(grpc_url, safe='')}"


def serve_web(log: Path, web_port: int, grpc_port: int, bind: str = DEFAULT_BIND) -> WebServer:
    """Serve a log to Rerun's web viewer from this machine, listening on `bind` (both ports;
    returns once everything is sent)."""
    from coopgrasp.replay.rerun import open_stream, send

    check_ports(bind, web_port, grpc_port)
    rec, data = open_stream(log)
    # localhost in the URLs (loopback): through an SSH tunnel the browser reaches both there
    grpc_url = serve_grpc(rec, bind, grpc_port)
    page_server = start_web_viewer(bind, web_port, grpc_url)
    try:
        send(rec, data, log)
        rec.flush()
    except BaseException:
        stop_process(page_server)
        raise
    page = web_page(bind, web_port, grpc_url)
    return WebServer(page, grpc_url, web_port, grpc_port, rec, page_server, bind)


@contextlib.contextmanager
def headless_viewer(
    size: tuple[int, int] = (1600, 900), timeout_s: float = 60.0
) -> Iterator[tuple[Any, subprocess.Popen]]:
    """A viewer with no window (`rerun --headless`, drawn by the GPU's or a software Vulkan
    driver), on a free loopback port; yields (ViewerClient, process) and stops it afterwards."""
    port = free_port()
    err = Path(tempfile.mkstemp(prefix="coopgrasp-headless-", suffix=".log")[1])
    with open(err, "wb") as sink:
        proc = subprocess.Popen(
            [
                rerun_executable(),
                "--headless",
                "--port",
                str(port),
                "--bind",
                "127.0.0.1",
                "--window-size",
                f"{size[0]}x{size[1]}",
                "--hide-welcome-screen",
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=sink,
            env={**os.environ, "RERUN_APP_ONLY": "true"},
        )
    try:
        try:
            client = _wait_for_viewer(proc, f"rerun+http://127.0.0.1:{port}/proxy", err, timeout_s)
        except ViewerError as exc:
            if "adapter" in str(exc).lower() or "vulkan" in str(exc).lower():
                raise ViewerError(
                    f"{exc}; the off-screen viewer needs a Vulkan driver, e.g. a software one "
                    "(Debian: apt-get install mesa-vulkan-drivers)"
                ) from None
            raise
        yield client, proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        err.unlink(missing_ok=True)


def _settled(shoot: Any, tries: int = 30, pause_s: float = 0.25) -> bytes:
    """The first of two identical consecutive pictures: the plots have fitted their axes and the
    viewer's start-up notices have faded (about 1.5 s); the last picture after `tries`."""
    last = shoot()
    for _ in range(tries):
        time.sleep(pause_s)
        png = shoot()
        if png == last:
            return png
        last = png
    return last


def screenshot(
    rrd: Path,
    at_s: float | None = None,
    size: tuple[int, int] = (1600, 900),
    views: bool = False,
    timeout_s: float = 60.0,
    warn: Callable[[str], object] | None = None,
) -> tuple[bytes, dict[str, bytes]]:
    """A PNG of the viewer showing `rrd` at `at_s` seconds (None: the end of the recording),
    and, if `views`, a PNG of each view by its name. A time past the end shows the end, and
    `warn` is told so."""
    with headless_viewer(size, timeout_s) as (client, _):
        client.open(str(rrd.resolve()))
        deadline = time.monotonic() + timeout_s
        while True:
            state = client.get_state()
            if not state.loading and state.views:
                recs = [r for r in state.recordings if r.store_id == state.active_recording]
                line = [t for r in recs for t in r.timelines if t.name == TIMELINE]
                if line or not any(r.timelines for r in recs):
                    break
            if time.monotonic() > deadline:
                raise ViewerError(f"the off-screen viewer did not load {rrd} in {timeout_s:.0f} s")
            time.sleep(0.1)
        if line:
            end = line[0].end or 0
            t_ns = end if at_s is None else min(int(round(at_s * 1e9)), end)
            if at_s is not None and at_s * 1e9 > end and warn is not None:
                warn(
                    f"--at {at_s:g} s is past the end of the recording ({end * 1e-9:.3f} s): "
                    "the picture shows its end"
                )
            client.set_time(TIMELINE, duration=t_ns * 1e-9, play_state="paused")
        whole = _settled(client.take_screenshot)
        parts = {}
        if views:
            for v in client.get_state().views:
                parts[v.name] = _settled(lambda v=v: client.take_screenshot(v.view_id), tries=8)
        return whole, parts
