"""Every source of events drained into the run's result and its log, once per tick.

Declared events act first, before the robots' steps of their tick, so a fault declared for
tick k corrupts tick k's sample (a condition on the forces sees the last tick's); then the
robots' chains run; then what the link, the watchers, the supervisor and the truth check
recorded during them is drained."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from coopgrasp.control.safety import Supervisor
from coopgrasp.core.protocols import Event, LinkDiagnostics
from coopgrasp.core.records import EventRecord


class EventDrain:
    """Declared events (`declared`, before the robots), then a backend's link reports, the
    watchers', the supervisor's and the truth check's records (`__call__`, after them)."""

    def __init__(
        self,
        events: list[Event],
        world: object,
        supervisor: Supervisor,
        link: LinkDiagnostics | None,
        emit: Callable[[EventRecord], None],
        watch: Callable[[float], list[EventRecord]] | None = None,
        truth: list[EventRecord] | None = None,
    ) -> None:
        self.events = events
        self.world = world
        self.supervisor = supervisor
        self.link = link
        self.emit = emit
        self._logged = 0  # supervisor records already emitted
        self.watch = watch  # e.g. unsensed contacts: more records per tick
        self.truth = truth if truth is not None else []  # the truth check's records
        self._truth_logged = 0

    def declared(self, t_s: float, forces_n: np.ndarray) -> None:
        """Update the declared events at the start of tick t_s (forces_n: the last tick's
        measured forces); emit what they did."""
        emit = self.emit
        for event in self.events:
            for record in event.update(t_s, forces_n, self.world):
                emit(record)

    def __call__(self, t_s: float) -> None:
        """Emit what the link, the watchers, the supervisor and the truth check recorded."""
        emit = self.emit
        if self.link is not None:
            for record in self.link.drain_link_events():
                emit(record)
        if self.watch is not None:
            for record in self.watch(t_s):
                emit(record)
        records = self.supervisor.events
        if len(records) > self._logged:
            for record in records[self._logged :]:
                emit(record)
            self._logged = len(records)
        truth = self.truth
        if len(truth) > self._truth_logged:
            for record in truth[self._truth_logged :]:
                emit(record)
            self._truth_logged = len(truth)
