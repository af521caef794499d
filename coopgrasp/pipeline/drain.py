"""Every source of events drained into the run's result and its log, once per tick."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from coopgrasp.control.safety import Supervisor
from coopgrasp.core.protocols import Event, LinkDiagnostics
from coopgrasp.core.records import EventRecord


class EventDrain:
    """Declared events, a backend's link reports and the supervisor's records, in that order."""

    def __init__(
        self,
        events: list[Event],
        world: object,
        supervisor: Supervisor,
        link: LinkDiagnostics | None,
        emit: Callable[[EventRecord], None],
        watch: Callable[[float], list[EventRecord]] | None = None,
    ) -> None:
        self.events = events
        self.world = world
        self.supervisor = supervisor
        self.link = link
        self.emit = emit
        self._logged = 0  # supervisor records already emitted
        self.watch = watch  # e.g. unsensed contacts: more records per tick

    def __call__(self, t_s: float, forces_n: np.ndarray) -> None:
        """Update the declared events with this tick's forces; emit what happened."""
        emit = self.emit
        for event in self.events:
            for record in event.update(t_s, forces_n, self.world):
                emit(record)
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
