"""When the loop may hand whole ticks to one compiled call, and what it updates after one.

A span (native/span.py) runs ticks whose Python-only work would be a no-op. This module is
the Python side of that promise: it offers a span only while no robot's tick needs Python (a
sensor fault, a latched stop, a condition a Python tick left to clear), every declared event
can say when it may next act (`Foreseeable`), and the truth check's state is handed over; and
after a span it brings the loop's, the backend's and the robots' Python state up to date.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from coopgrasp.core.protocols import (
    Foreseeable,
    LinkDiagnostics,
    ReportsLinkContacts,
    StepsNatively,
)
from coopgrasp.pipeline.build import Runtime
from coopgrasp.pipeline.clock import WallClock
from coopgrasp.pipeline.truth import TruthCheck

#: span(k) -> k1: ticks [k, k1) done in one compiled call, up to the next flush at most, and
#: the flush made if k1 is one (k1 == k: none; the loop runs tick k)
Span = Callable[[int], int]


def why_no_span(runtime: Runtime) -> str:
    """'' when this run's ticks can go in spans, else why not (for tests and --debug)."""
    if not runtime.spans:
        return "spans are off for this run"
    if not isinstance(runtime.backend, StepsNatively):
        return f"the {runtime.experiment.backend.type} backend is stepped from Python"
    if runtime.backend.native_stepper() is None:
        return f"the {runtime.experiment.backend.type} backend's native step is not built"
    if isinstance(runtime.backend, ReportsLinkContacts | LinkDiagnostics):
        return "the backend reports link contacts or link events, which the loop drains per tick"
    if isinstance(runtime.clock, WallClock):
        return "the loop keeps to the wall clock"
    if not runtime.channels or any(ch.native is None for ch in runtime.channels):
        return "a robot runs its Python components"
    if not all(isinstance(event, Foreseeable) for event in runtime.events):
        return "an event cannot say when it will act"
    return ""


def spanner(
    runtime: Runtime,
    loop: dict[str, np.ndarray],
    truth: TruthCheck | None,
    start_ns: Callable[[], int],
    flush: Callable[[int], None],
    flush_ticks: int,
) -> Span | None:
    """The loop's span function, or None when this run cannot use spans (why_no_span).
    `loop` holds the loop's 'forces', 'xd' and 'xc' buffers; start_ns() the loop's start
    (perf_counter_ns, as its wall_ns column counts); flush(upto) the loop's flush, every
    `flush_ticks` ticks."""
    if why_no_span(runtime):
        return None
    from coopgrasp.native.span import NativeSpan
    from coopgrasp.native.tree import Unsupported

    h = runtime.history
    try:
        native = NativeSpan(len(runtime.channels))
        span = _LoopSpan(runtime, native, loop, truth, start_ns, flush, flush_ticks)
        stepper = runtime.backend.native_stepper()
        native.bind(stepper, span.channels, loop, h, h.rows, runtime.clock.period_ns)
    except Unsupported:
        return None
    runtime.span = native
    return span


class _LoopSpan:
    """span(k) for one run's loop (see Span): whether tick k may start a span, the span, and
    the Python state brought up to date after it."""

    def __init__(
        self,
        runtime: Runtime,
        native: Any,
        loop: dict[str, np.ndarray],
        truth: TruthCheck | None,
        start_ns: Callable[[], int],
        flush: Callable[[int], None],
        flush_ticks: int,
    ) -> None:
        self.native, self.loop, self.truth = native, loop, truth
        self.start_ns, self.flush, self.flush_ticks = start_ns, flush, flush_ticks
        self.backend, self.h, self.sup = runtime.backend, runtime.history, runtime.supervisor
        self.channels = [ch.native for ch in runtime.channels]
        self.faults = [runtime.world.faults[ch.name] for ch in runtime.channels]
        self.readings = [self.backend.read(i) for i in range(len(self.channels))]
        self.events, self.clock = runtime.events, runtime.clock

    def _ready(self, k: int) -> bool:
        """Tick k may start a span: nothing needs a Python tick, and the events can say when
        they may act (their conditions are set)."""
        if self.sup.stopped_at is not None:
            return False  # a stop's ramp
        for ch, f in zip(self.channels, self.faults, strict=True):
            if not ch.settled or f.mode is not None:
                return False
        quiet = []
        for event in self.events:
            q = event.quiet()
            if q is None:
                return False
            quiet += q
        return self.native.conditions(quiet)

    def __call__(self, k: int) -> int:
        if not self._ready(k):
            return k
        h, native, flush_ticks = self.h, self.native, self.flush_ticks
        native.truth(self.truth, False)
        k_end = min(h.n_ticks, k + flush_ticks - k % flush_ticks)
        if h.ring:
            k_end = min(k_end, (k // h.rows + 1) * h.rows)
        k1 = native.run(k, k_end, [r.force_true_n for r in self.readings], self.start_ns())
        if k1 > k:
            self._after(k, k1)
            if k1 % flush_ticks == 0:
                self.flush(k1)
        return k1

    def _after(self, k: int, k1: int) -> None:
        self.h.count = k1
        clock = self.clock
        clock.tick = k1
        forces = self.loop["forces"].tolist()
        t_last = (k1 - 1) * clock.period_ns * 1e-9
        for ch, f, force in zip(self.channels, self.faults, forces, strict=True):
            ch.native_ticks += k1 - k
            f.last, f.last_t = force, t_last  # as the channel's step keeps the sensor line
        self.backend.stepped_natively(k1 - k, self.native.force_true_after(), self.native.failure)
