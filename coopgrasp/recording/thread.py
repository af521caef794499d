"""The log written by a thread of this process (the fallback of the writer process)."""

from __future__ import annotations

import queue
import threading
from pathlib import Path
from typing import Any

from coopgrasp.core.history import History
from coopgrasp.core.records import EventRecord
from coopgrasp.recording.recorder import LogCore, RecorderError


class Recorder:
    """The log written by a thread of this process: the loop calls flush, event and close."""

    def __init__(self, path: Path, history: History, **options: Any) -> None:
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
        self._thread = threading.Thread(target=self._work, name="coopgrasp-recorder", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while True:
            job, arg = self._jobs.get()
            try:
                if self._error is None:
                    if job == "flush":
                        self.core.write_rows(arg)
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

    def flush(self, upto: int) -> None:
        """Queue rows [done, upto) for encoding and writing, once the last flush is written."""
        self._check()
        self._flush_slot.acquire()
        self._check()
        self._jobs.put(("flush", upto))

    def event(self, record: EventRecord) -> None:
        """Queue one event for /events."""
        self._check()
        self._jobs.put(("event", record))

    def close(self, upto: int) -> None:
        """Write what is left, finalise the file and stop the writer thread."""
        self._jobs.put(("flush", upto))
        self._jobs.put(("stop", None))
        self._thread.join()
        try:
            if self._error is None:
                self.core.finish()
            else:
                self.core.abandon()
        finally:
            self._check()
