"""Interpreter settings for a wall-clock run, restored when it ends."""

from __future__ import annotations

import contextlib
import ctypes
import gc
import os
import platform
import sys
from collections.abc import Callable, Iterator

#: GIL switch interval during wall-clock runs (s): how long another thread may keep the loop
#: waiting past a deadline.
WALL_SWITCH_INTERVAL_S = 0.0002
#: the thread's timer slack during wall-clock runs (ns): how late the kernel may end a sleep or
#: a select's timeout to merge wakeups (Linux's default is 50 us, a twentieth of a 1 kHz period)
WALL_TIMER_SLACK_NS = 1_000

#: the thread's fair-scheduler slice during wall-clock runs (ns): shorter than the kernel's
#: default (0.7 ms x (1 + log2 CPUs), 1.4 ms on 2 cores), so a loop waking for its deadline
#: preempts a process that has run for longer than that (EEVDF's short-slice preemption),
#: and longer than a tick's work, so the loop is not cut mid-tick for one that has not
WALL_SLICE_NS = 300_000

_PR_SET_TIMERSLACK, _PR_GET_TIMERSLACK = 29, 30  # prctl(2) options (Linux)


def _prctl() -> Callable[..., int] | None:
    """libc's prctl, or None where there is none (not Linux)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


class _SchedAttr(ctypes.Structure):
    """struct sched_attr of sched_setattr(2)."""

    _fields_ = [
        ("size", ctypes.c_uint32),
        ("sched_policy", ctypes.c_uint32),
        ("sched_flags", ctypes.c_uint64),
        ("sched_nice", ctypes.c_int32),
        ("sched_priority", ctypes.c_uint32),
        ("sched_runtime", ctypes.c_uint64),  # the fair scheduler's slice (ns; 0: its default)
        ("sched_deadline", ctypes.c_uint64),
        ("sched_period", ctypes.c_uint64),
        ("sched_util_min", ctypes.c_uint32),
        ("sched_util_max", ctypes.c_uint32),
    ]


#: sched_setattr and sched_getattr's system call numbers, by machine (Linux)
_SCHED_ATTR_CALLS = {"x86_64": (314, 315), "aarch64": (274, 275)}


def set_slice(slice_ns: int) -> bool:
    """Ask the fair scheduler for this thread's time slice (ns; 0: the kernel's default): on
    EEVDF (Linux 6.12 and later) a waking thread with a shorter slice than the running one's
    preempts it at once instead of waiting out that one's slice (1.4 ms here). Needs no
    privilege; False where it cannot be set (another system, an older kernel, a real-time
    policy)."""
    calls = _SCHED_ATTR_CALLS.get(platform.machine()) if sys.platform == "linux" else None
    if calls is None:
        return False
    try:
        syscall = ctypes.CDLL(None, use_errno=True).syscall
    except (OSError, AttributeError):
        return False
    attr = _SchedAttr()
    attr.size = ctypes.sizeof(_SchedAttr)
    if syscall(calls[1], 0, ctypes.byref(attr), attr.size, 0) != 0:
        return False
    if attr.sched_policy != os.SCHED_OTHER:  # batch, idle or real time: not ours to change
        return False
    attr.sched_runtime, attr.sched_flags = slice_ns, 0
    return syscall(calls[0], 0, ctypes.byref(attr), 0) == 0


def set_timer_slack(slack_ns: int) -> int | None:
    """Set this thread's timer slack (ns); the one before, or None where it cannot be set.
    Needs no privilege (prctl PR_SET_TIMERSLACK)."""
    prctl = _prctl()
    if prctl is None:
        return None
    before = prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0)
    if before < 0 or prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0) != 0:
        return None
    return int(before)


@contextlib.contextmanager
def wall_clock_tuning(enabled: bool) -> Iterator[None]:
    """A short GIL switch interval, a frozen heap, a fine timer slack and a short scheduler
    slice while a real-time loop (or an emulated board) runs; each restored after it."""
    if not enabled:
        yield
        return
    switch = sys.getswitchinterval()
    slack = set_timer_slack(WALL_TIMER_SLACK_NS)  # sleeps and selects end when asked
    # a short slice: the loop (or a board's emulator) takes its CPU back from another
    # process as soon as it wakes for a deadline or a frame
    sliced = set_slice(WALL_SLICE_NS)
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
        if slack is not None:
            set_timer_slack(slack)
        if sliced:
            set_slice(0)
        gc.unfreeze()  # a caller's later work is collected as usual
