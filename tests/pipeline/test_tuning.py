"""Interpreter and scheduler settings of a wall-clock run: set while it runs, restored after."""

from __future__ import annotations

import ctypes
import gc
import sys

import pytest

from coopgrasp.pipeline import tuning

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux prctl")


def _slack_ns() -> int:
    return ctypes.CDLL(None).prctl(tuning._PR_GET_TIMERSLACK, 0, 0, 0, 0)


def _slice_ns() -> int | None:
    calls = tuning._SCHED_ATTR_CALLS.get(tuning.platform.machine())
    if calls is None:
        return None
    attr = tuning._SchedAttr()
    attr.size = ctypes.sizeof(attr)
    if ctypes.CDLL(None).syscall(calls[1], 0, ctypes.byref(attr), attr.size, 0) != 0:
        return None
    return int(attr.sched_runtime)


@linux_only
def test_timer_slack_is_fine_during_a_wall_clock_run_and_restored_after() -> None:
    before = _slack_ns()
    with tuning.wall_clock_tuning(True):
        assert _slack_ns() == tuning.WALL_TIMER_SLACK_NS
        assert sys.getswitchinterval() == pytest.approx(tuning.WALL_SWITCH_INTERVAL_S)
        assert gc.get_freeze_count() > 0
    assert _slack_ns() == before
    with tuning.wall_clock_tuning(False):  # a simulation: nothing changes
        assert _slack_ns() == before


@linux_only
def test_the_scheduler_slice_is_short_during_a_wall_clock_run_where_the_kernel_has_one() -> None:
    default = _slice_ns()
    if default is None or not tuning.set_slice(0):
        pytest.skip("no sched_setattr slice here (another machine or an older kernel)")
    with tuning.wall_clock_tuning(True):
        assert _slice_ns() == tuning.WALL_SLICE_NS
    assert _slice_ns() == default  # back to the kernel's own
