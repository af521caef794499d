"""Events declared in YAML: things that happen to the world at a time or once a condition holds.

An event object knows its trigger and what it does to the backend; the runner calls `update`
every tick and logs whatever it returns. Each event declares the backend action it `requires`,
checked when the pipeline is built.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from coopgrasp.backends.base import PUSH_OBJECT, SET_OBJECT_STIFFNESS, WITHDRAW_SUPPORT, Backend
from coopgrasp.config.components import (
    PushObjectConfig,
    SetObjectStiffnessConfig,
    WithdrawSupportConfig,
)
from coopgrasp.config.schema import EventBase


@dataclass(frozen=True)
class EventRecord:
    """One thing that happened, for the log and the summary."""

    t_s: float  # simulation time
    name: str  # event code, e.g. 'push_object.start'
    level: int  # 0 OK, 1 WARN, 2 ERROR (diagnostic_msgs levels)
    values: dict[str, str] = field(default_factory=dict)  # what exactly happened


class Trigger:
    """Fires once: at `t_s`, or when every measured force exceeds a threshold for `hold_s`."""

    def __init__(self, config: EventBase) -> None:
        self.t_s = config.t_s
        self.when = config.when
        self._since: float | None = None
        self.fired = False

    def check(self, t_s: float, forces_n: np.ndarray) -> bool:
        """Whether the event fires at this tick (True at most once)."""
        if self.fired:
            return False
        if self.t_s is not None:
            hit = t_s >= self.t_s - 1e-12
        else:
            assert self.when is not None
            above = bool(np.all(forces_n > self.when.all_forces_above_n))
            if not above:
                self._since = None
                hit = False
            else:
                self._since = t_s if self._since is None else self._since
                hit = t_s - self._since >= self.when.hold_s - 1e-12
        self.fired = hit
        return hit


class PushObject:
    """An external force on the object for a while."""

    requires = PUSH_OBJECT

    def __init__(self, config: PushObjectConfig, ctx: object = None) -> None:
        self.config = config
        self.trigger = Trigger(config)
        self.force = np.asarray(config.force_n, float)
        self.end_s: float | None = None

    def update(self, t_s: float, forces_n: np.ndarray, backend: Backend) -> list[EventRecord]:
        """Start the push when triggered, stop it after duration_s."""
        out = []
        if self.trigger.check(t_s, forces_n):
            backend.add_object_force(self.force)
            self.end_s = t_s + self.config.duration_s
            out.append(EventRecord(t_s, "push_object.start", 0, _vec("force_n", self.force)))
        if self.end_s is not None and t_s >= self.end_s - 1e-12:
            backend.add_object_force(-self.force)
            self.end_s = None
            out.append(EventRecord(t_s, "push_object.end", 0, _vec("force_n", self.force)))
        return out


class WithdrawSupport:
    """Removes the object's support."""

    requires = WITHDRAW_SUPPORT

    def __init__(self, config: WithdrawSupportConfig, ctx: object = None) -> None:
        self.trigger = Trigger(config)

    def update(self, t_s: float, forces_n: np.ndarray, backend: Backend) -> list[EventRecord]:
        """Withdraw once triggered."""
        if not self.trigger.check(t_s, forces_n):
            return []
        backend.withdraw_support()
        return [EventRecord(t_s, "withdraw_support", 0, _vec("forces_n", forces_n))]


class SetObjectStiffness:
    """Changes the object's true stiffness."""

    requires = SET_OBJECT_STIFFNESS

    def __init__(self, config: SetObjectStiffnessConfig, ctx: object = None) -> None:
        self.config = config
        self.trigger = Trigger(config)

    def update(self, t_s: float, forces_n: np.ndarray, backend: Backend) -> list[EventRecord]:
        """Apply the new stiffness once triggered."""
        if not self.trigger.check(t_s, forces_n):
            return []
        backend.set_object_stiffness(self.config.stiffness_n_per_m)
        k = self.config.stiffness_n_per_m
        return [EventRecord(t_s, "set_object_stiffness", 0, {"stiffness_n_per_m": f"{k:g}"})]


def _vec(name: str, v: np.ndarray) -> dict[str, str]:
    return {name: "[" + ", ".join(f"{x:.6g}" for x in v) + "]"}
