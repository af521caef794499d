"""The log written by a separate process: the control loop never waits for its GIL.

The loop's History lives in a shared file mapping (`History.shared`); the writer process maps
it and gets only "rows up to k are written" and the events through a pipe. Encoding, /tf
forward kinematics, compression and file I/O all run there, on the other core. If the loop's
process dies (even by SIGKILL), the pipe closes and the writer finalises the file with every
row that had been flushed to it.

The loop starts only once the writer has mapped the History and put the log's header on disk
(a log that cannot be written stops the run before its first tick); the loop's handle on the
shared memory is dropped then, so nothing of it outlives both processes. The writer answers
every flush once it is written, and the loop sends a flush only once the one before it is
answered: the file trails the loop by at most two flush periods (back-pressure, no queue).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from coopgrasp.core.history import History
from coopgrasp.core.records import EventRecord
from coopgrasp.recording.recorder import RecorderError
from coopgrasp.recording.writer import partial_path

# Run a module of this coopgrasp as __main__ in a child interpreter: -P keeps the current
# folder off sys.path (a `coopgrasp/` there would otherwise be imported instead of this one;
# PYTHONPATH still applies), and the folder this package came from (argv[1]) is put first
# only if the child's path lacks it (a parent that imported coopgrasp from its cwd).
_CHILD_BOOT = (
    "import runpy, sys\n"
    "root = sys.argv.pop(1)\n"
    "if root not in sys.path: sys.path.insert(0, root)\n"
    "runpy.run_module(sys.argv.pop(1), run_name='__main__', alter_sys=True)\n"
)


def child_command(module: str, *args: str) -> list[str]:
    """The command line that runs `module` of the very coopgrasp this process imported, as
    `__main__`, in a fresh interpreter, with `args` as its sys.argv[1:]: the current folder
    is not on its sys.path, so no `coopgrasp/` package there is imported (the writer and the
    live view use it)."""
    import coopgrasp

    root = str(Path(coopgrasp.__file__).resolve().parent.parent)
    return [sys.executable, "-P", "-c", _CHILD_BOOT, root, module, *args]


#: How long close() waits for the writer to finish the file (s); it has only the last flush
#: period's rows left to write.
CLOSE_TIMEOUT_S = 120.0
#: The writer's scheduling niceness relative to the loop's process.
WRITER_NICE = 10


def _yield_to_the_loop() -> None:
    """The control loop comes first when the cores are busy; the writer only has to keep up
    on average (its backlog is bounded by the pipe): a lower weight, and the batch policy,
    under which its wake-ups (a flush every 0.25 s, then milliseconds of encoding) never
    preempt the loop or an emulated board (it keeps its share of the CPU: it cannot starve)."""
    with contextlib.suppress(OSError):
        os.nice(WRITER_NICE)
    with contextlib.suppress(OSError, AttributeError):  # Linux only; needs no privilege
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))


def _writer_main(conn: Any) -> None:
    """The writer process: map the History, then write what the loop reports as flushed."""
    try:
        _, (path, shape, shared, options) = conn.recv()
    except (EOFError, OSError):
        return
    # Ctrl-C reaches the whole process group: the loop stops and tells us; we finish the file
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _yield_to_the_loop()
    from coopgrasp.recording.recorder import LogCore

    try:
        history = History.attach(shape, Path(shared))
        core = LogCore(path, history, **options)
    except BaseException as exc:  # noqa: BLE001 - reported to the loop, which stops
        conn.send(("error", str(exc)))
        return
    upto, failed = 0, False
    try:
        conn.send(("ready", None))
        gone = False
    except OSError:  # the loop stopped (a signal) while we started: finish the empty log
        gone = True
    while True:
        try:
            if gone:
                raise EOFError
            job, arg = conn.recv()
        except (EOFError, OSError):  # the loop's process is gone: keep what it flushed
            job, arg = "orphaned", upto
        try:
            if failed:
                if job in ("stop", "orphaned"):
                    return
                continue
            if job == "flush":
                core.write_rows(arg)
                upto = arg
                with contextlib.suppress(OSError):  # the loop is gone: the next recv says so
                    conn.send(("flushed", arg))
            elif job == "event":
                core.write_event(arg)
            elif job in ("stop", "orphaned"):
                core.write_rows(arg)
                core.finish()
                if job == "stop":  # a loop that gave up waiting is gone: the file is done
                    with contextlib.suppress(OSError):
                        conn.send(("done", None))
                return
        except BaseException as exc:  # noqa: BLE001 - a full disk, say: report, keep the file
            failed = True
            with contextlib.suppress(Exception):
                core.abandon()
            with contextlib.suppress(Exception):
                conn.send(("error", str(exc)))
            if job in ("stop", "orphaned"):
                return


class ProcessRecorder:
    """The loop's handle on a writer process (same calls as `Recorder`)."""

    def __init__(
        self,
        path: Path,
        history: History,
        wait_ready: bool = True,
        never_wait: bool = False,
        **options: Any,
    ) -> None:
        """Start the writer and wait until it has mapped the History and written the log's
        header (`wait_ready` False: not waiting, for tests of a writer's start-up only).
        `never_wait` (a wall-clock loop): `flush` never blocks on a writer that is behind; the
        loop reads `lag_s` and stops (recorder.lag) instead."""
        if history.shared_path is None:
            raise ValueError("ProcessRecorder needs a History made by History.shared")
        self.path = Path(path)
        self.history = history
        # fail here, in the loop's process, on a folder the writer could not write either
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RecorderError(f"cannot write the log {self.path}: {exc}") from exc
        if not os.access(self.path.parent, os.W_OK):
            raise RecorderError(f"cannot write the log {self.path}: its folder is not writable")
        # A fresh interpreter running this module (not multiprocessing's spawn, which would
        # re-run the caller's __main__, and not fork, which would copy the loop's threads),
        # talking over a socket pair.
        ours, theirs = socket.socketpair()
        fds = (theirs.fileno(),) + ((history.shared_fd,) if history.shared_fd >= 0 else ())
        self._proc = subprocess.Popen(
            child_command("coopgrasp.recording.process", str(theirs.fileno())),
            pass_fds=fds,
            stdin=subprocess.DEVNULL,
        )
        theirs.close()
        self._conn = Connection(ours.detach())
        self._error: str | None = None
        self._closed = False
        self._sent = 0  # rows of the last flush sent ...
        self._written = 0  # ... and of the last the writer answered
        self._sent_ns = 0  # when that flush was sent (perf_counter_ns)
        self._never_wait = never_wait
        self._send(("open", (self.path, history.shape, str(history.shared_path), options)))
        if wait_ready:
            self._wait_ready()

    def wait_ready(self) -> None:
        """Wait until the writer has mapped the History and written the log's header (what
        the constructor does unless `wait_ready` is False)."""
        self._wait_ready()

    def _wait_ready(self) -> None:
        try:
            if not self._conn.poll(CLOSE_TIMEOUT_S):
                raise RecorderError(f"cannot write the log {self.path}: the writer did not start")
            kind, arg = self._conn.recv()
        except (EOFError, OSError) as exc:
            self._abort()
            raise RecorderError(
                f"cannot write the log {self.path}: the writer process ended at its start"
            ) from exc
        except BaseException:  # a signal while the writer starts: it must not outlive us
            self._abort()
            raise
        # the writer has mapped the shared memory: drop our name/descriptor of it
        self.history.release()
        if kind == "error":
            self._error = arg
            self._abort()
            self._check()

    def _abort(self) -> None:
        """End a writer that could not start (or must not: the run stops before its loop)."""
        self._closed = True
        with contextlib.suppress(OSError):
            self._conn.close()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self._proc.wait(timeout=CLOSE_TIMEOUT_S)
        self.history.release()

    def _poll(self) -> None:
        while self._conn.poll():
            kind, arg = self._conn.recv()
            if kind == "error" and self._error is None:
                self._error = arg
            elif kind == "flushed":
                self._written = arg

    def _check(self) -> None:
        try:
            self._poll()
        except (EOFError, OSError):
            if self._error is None:
                self._error = "the writer process ended unexpectedly"
        if self._error is not None:
            raise RecorderError(f"cannot write the log {self.path}: {self._error}")

    def _send(self, message: tuple[str, Any]) -> None:
        try:
            self._conn.send(message)
        except (BrokenPipeError, OSError) as exc:
            self._check()
            raise RecorderError(f"cannot write the log {self.path}: the writer is gone") from exc

    # --- called from the control loop --------------------------------------------------------

    @property
    def writer_name(self) -> str:
        """The writer, as messages name it."""
        return f"the log writer (process {self._proc.pid})"

    @property
    def written(self) -> int:
        """Rows [.., written) the writer has said are in the file."""
        return self._written

    def lag_s(self) -> float:
        """How long the writer has owed the answer to the last flush sent (wall s; 0 when it
        has answered every one)."""
        with contextlib.suppress(EOFError, OSError):  # a writer gone: flush/close say so
            self._poll()
        if self._written >= self._sent:
            return 0.0
        return (time.perf_counter_ns() - self._sent_ns) * 1e-9

    def flush(self, upto: int) -> None:
        """Tell the writer that rows [.., upto) are complete, once it has written the rows of
        the flush before (back-pressure: the file trails by at most two flush periods). With
        `never_wait`, a writer still busy with the flush before is not waited for: this one
        is left for the next call (or `close`), and `lag_s` grows."""
        self._check()
        if self._never_wait:
            if self._written < self._sent:
                return
            self._send(("flush", upto))
            self._sent, self._sent_ns = upto, time.perf_counter_ns()
            return
        while self._written < self._sent and self._error is None:
            try:
                if not self._conn.poll(CLOSE_TIMEOUT_S):
                    self._error = "the writer stopped answering"
                self._poll()
            except (EOFError, OSError):
                break  # reported by _check
        self._check()
        self._send(("flush", upto))
        self._sent, self._sent_ns = upto, time.perf_counter_ns()

    def event(self, record: EventRecord) -> None:
        """Send one event for /events."""
        self._check()
        self._send(("event", record))

    def close(self, upto: int, timeout_s: float = CLOSE_TIMEOUT_S) -> None:
        """Write what is left, finalise the file, end the writer process. With a `timeout_s`
        shorter than CLOSE_TIMEOUT_S (after an interrupt), a writer still busy then — or when a
        signal interrupts this wait — is left to finish the file on its own (it has the stop
        request), and RecorderError says where the log stands."""
        if self._closed:
            return
        self._closed = True
        give_up = timeout_s < CLOSE_TIMEOUT_S
        deadline = time.monotonic() + timeout_s
        try:
            with contextlib.suppress(RecorderError):
                self._send(("stop", upto))
            finished = False
            while not finished:
                try:
                    answered = self._conn.poll(max(0.0, deadline - time.monotonic()))
                except KeyboardInterrupt:  # a second Ctrl-C: stop waiting at once
                    self._leave("was interrupted")
                    raise
                if not answered and give_up:
                    self._leave(f"did not finish within {timeout_s:g} s")
                    break
                if not answered:
                    self._error = self._error or "the writer did not finish in time"
                    self._proc.kill()
                    break
                try:
                    kind, arg = self._conn.recv()
                except (EOFError, OSError):
                    self._error = self._error or "the writer process ended unexpectedly"
                    break
                if kind == "error":
                    self._error = self._error or arg
                    finished = True
                finished = finished or kind == "done"
            if not self.left_running:
                try:
                    self._proc.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    if give_up:
                        self._leave(f"did not end within {timeout_s:g} s")
                    else:
                        self._proc.kill()
        finally:
            self._conn.close()
            self.history.release()
        if self.left_running:
            raise RecorderError(self._error or "")
        if self._error is not None:
            raise RecorderError(f"cannot write the log {self.path}: {self._error}")

    #: set when close() left the writer to finish the file on its own
    left_running = False

    @property
    def left_note(self) -> str | None:
        """Where the log stands, if close() left the writer to finish it on its own."""
        return self._error if self.left_running else None

    def _leave(self, why: str) -> None:
        """Stop waiting for a writer that has the stop request: it finishes the file when it
        can (a stalled disk, a stopped process); say where the log stands meanwhile."""
        self.left_running = True
        where = self.path if self.path.exists() else partial_path(self.path)
        self._error = (
            f"{self.writer_name} {why}: it is left to finish {self.path} on its own; until it "
            f"does, {where} is readable up to its last flush (`coopgrasp log recover {where} "
            "OUT.mcap` writes a finalised copy)"
        )


if __name__ == "__main__":
    _writer_main(Connection(int(sys.argv[1])))
