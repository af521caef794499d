"""Interpreter settings for a wall-clock run, restored when it ends."""

from __future__ import annotations

import contextlib
import gc
import sys
from collections.abc import Iterator

#: GIL switch interval during wall-clock runs (s): how long another thread may keep the loop
#: waiting past a deadline.
WALL_SWITCH_INTERVAL_S = 0.0002


@contextlib.contextmanager
def wall_clock_tuning(enabled: bool) -> Iterator[None]:
    """A short GIL switch interval and a frozen heap while a real-time loop runs."""
    if not enabled:
        yield
        return
    switch = sys.getswitchinterval()
    # another thread (a writer thread's, a plugin's) must not hold the GIL for CPython's
    # default 5 ms when the loop wakes for a deadline
    sys.setswitchinterval(WALL_SWITCH_INTERVAL_S)
    # everything built so far is permanent: no collection pass walks it mid-run
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        sys.setswitchinterval(switch)
        gc.unfreeze()  # a caller's later work is collected as usual
