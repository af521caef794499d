"""Device emulators in their own processes, on real ptys, for the hardware tests."""

from __future__ import annotations

import contextlib
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from tests.conftest import ROOT

HW = ROOT / "experiments" / "stable_grasp_hw.yaml"
CLI = [sys.executable, "-m", "coopgrasp.cli"]


class EmulatorProcess:
    """A running `coopgrasp emulate` and what it printed (read by a thread, line by line)."""

    def __init__(self, proc: subprocess.Popen, ports: dict[str, Path]) -> None:
        self.proc = proc
        self.ports = ports
        self.lines: list[str] = []
        self._queue: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)

    def read_until(self, text: str, timeout_s: float) -> str:
        """Read stdout lines until one contains `text`; AssertionError on timeout."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self._queue.get(timeout=left)
            except queue.Empty:
                break
            if line is None:
                break
            self.lines.append(line)
            if text in line:
                return line
        raise AssertionError(f"emulator never printed {text!r}; it printed: {self.lines}")

    def finish(self, timeout_s: float = 20) -> list[str]:
        """Stop the emulator (SIGTERM: it closes its ptys and prints its counters); every line
        it printed."""
        if self.proc.poll() is None:
            self.proc.terminate()
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self._queue.get(timeout=left)
            except queue.Empty:
                break
            if line is None:
                break
            self.lines.append(line)
        return self.lines


@contextlib.contextmanager
def emulate(tmp_path: Path, robots: list[str], *args: str) -> Iterator[EmulatorProcess]:
    """One emulator process for `robots`, their ptys linked in tmp_path."""
    ports = {r: tmp_path / f"{r}.tty" for r in robots}
    cmd = [*CLI, "emulate", str(HW)]
    for r in robots:
        cmd += ["--robot", r, "--port", f"{r}={ports[r]}"]
    proc = subprocess.Popen(
        [*cmd, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1
    )
    emu = EmulatorProcess(proc, ports)
    try:
        emu.read_until("ready", 60)
        yield emu
    finally:
        if proc.poll() is None:
            proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def port_overrides(ports: dict[str, Path]) -> list[str]:
    """`--set` arguments pointing each robot's driver at its emulated port."""
    out = []
    for robot, path in ports.items():
        out += ["--set", f"robots.{robot}.driver.port={path}"]
    return out
