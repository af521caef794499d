"""The log written by a thread of this process (the fallback of the writer process)."""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path
from typing import Any

from coopgrasp.core.history import History
from coopgrasp.core.records import EventRecord
from coopgrasp.recording.recorder import LogCore, RecorderError


class Recorder:
    """The log written by a thread of this process: the loop calls flush, event and close."""

    def __init__(
        self, path: Path, history: History, never_wait: bool = False, **options: Any
    ) -> None:
        """The header written here; `never_wait` (a wall-clock loop): `flush` never blocks on
        a writer thread still busy with the flush before (the loop reads `lag_s`)."""
        try:
            self.core = LogCore(path, history, **options)
        except OSError as exc:  # the header could not be written: the run must not start
            raise RecorderError(f"cannot write the log {path}: {exc}") from exc
        self.path = self.core.path
        # back-pressure: a flush is queued only once the one before it is written, so the file
        # trails the loop by at most two flush periods (a simulation faster than the disk
        # waits for the writer instead of queueing a backlog a crash would lose)
        self._jobs: queue.Queue = queue.Queue()
        self._flush_slot = threading.Semaphore(1)
        self._error: BaseException | None = None
        self._never_wait = never_wait
        self._sent = self._written = 0  # rows of the last flush queued / written
        self._sent_ns = 0  # when it was queued (perf_counter_ns)
        self._thread = threading.Thread(target=self._work, name="coopgrasp-recorder", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while True:
            job, arg = self._jobs.get()
            try:
                if self._error is None:
                    if job == "flush":
                        self.core.write_rows(arg)
                        self._written = arg
                    elif job == "event":
                        self.core.write_event(arg)
                if job == "stop":
                    return
            except BaseException as exc:  # kept and re-raised in the loop's thread
                self._error = exc
            finally:
                if job == "flush":
                    self._flush_slot.release()
                self._jobs.task_done()

    def _check(self) -> None:
        if self._error is not None:
            err = self._error
            raise RecorderError(f"cannot write the log {self.path}: {err}") from err

    # --- called from the control loop --------------------------------------------------------

    writer_name = "the log writer thread"
    left_note: str | None = None  # (a thread is never left to finish on its own)

    @property
    def written(self) -> int:
        """Rows [.., written) the writer has put in the file."""
        return self._written

    def lag_s(self) -> float:
        """How long the writer has owed the last flush queued (wall s; 0 once written)."""
        if self._written >= self._sent:
            return 0.0
        return (time.perf_counter_ns() - self._sent_ns) * 1e-9

    def flush(self, upto: int) -> None:
        """Queue rows [done, upto) for encoding and writing, once the last flush is written
        (with `never_wait`, a flush that finds the writer busy is left for the next one)."""
        self._check()
        if not self._flush_slot.acquire(blocking=not self._never_wait):
            return
        self._check()
        self._sent, self._sent_ns = upto, time.perf_counter_ns()
        self._jobs.put(("flush", upto))

    def event(self, record: EventRecord) -> None:
        """Queue one event for /events."""
        self._check()
        self._jobs.put(("event", record))

    def close(self, upto: int, timeout_s: float | None = None) -> None:
        """Write what is left, finalise the file and stop the writer thread (waiting at most
        `timeout_s`, after an interrupt: a thread still writing then leaves the file readable
        up to its last flush, unfinalised)."""
        self._jobs.put(("flush", upto))
        self._jobs.put(("stop", None))
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            raise RecorderError(
                f"{self.writer_name} did not finish within {timeout_s:g} s: {self.path} is "
                f"readable up to its last flush (`coopgrasp log recover {self.path} OUT.mcap` "
                "writes a finalised copy)"
            )
        try:
            if self._error is None:
                self.core.finish()
            else:
                self.core.abandon()
        finally:
            self._check()
