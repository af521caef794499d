"""Events declared in YAML: things that happen to the world at a time or once a condition holds.

An event object knows its trigger and what it does to the backend; the runner calls `update`
every tick and logs whatever it returns. Each event declares the backend capability it
`requires` (a Protocol of coopgrasp.core.protocols), checked with isinstance when the pipeline
is built, so a backend gains an event by implementing that capability alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from coopgrasp.config.components import (
    PushObjectConfig,
    SetObjectStiffnessConfig,
    WithdrawSupportConfig,
)
from coopgrasp.config.schema import EventBase
from coopgrasp.core.protocols import (
    ChangesObjectFriction,
    ChangesObjectStiffness,
    DisplacesObject,
    PushesObject,
    WithdrawsSupport,
)
from coopgrasp.core.records import EventRecord, Quiet


@dataclass
class World:
    """What events act on: the backend, each robot's sensor line and X_d offset."""

    backend: Any  # the Backend
    faults: dict[str, Any]  # robot name -> SensorFaults
    offsets: dict[str, np.ndarray]  # robot name -> offset added to X_d (world, m)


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

    def quiet(self) -> Quiet:
        """While `check` returns False and changes nothing (as of its last call)."""
        if self.fired:
            return Quiet()
        if self.t_s is not None:
            return Quiet(0.0, self.t_s - 1e-12)
        assert self.when is not None
        threshold = self.when.all_forces_above_n
        if self._since is None:  # while the forces are not all above
            return Quiet(above_n=threshold, above=False)
        return Quiet(self._since, self.when.hold_s - 1e-12, threshold, True)


def _quiet(trigger: Trigger, end_s: float | None) -> list[Quiet]:
    """An event's quiet conditions: its trigger's, and its end's when it has begun."""
    if end_s is None:
        return [trigger.quiet()]
    return [trigger.quiet(), Quiet(0.0, end_s - 1e-12)]


class PushObject:
    """An external force on the object for a while."""

    requires: type | None = PushesObject

    def __init__(self, config: PushObjectConfig, ctx: object = None) -> None:
        self.config = config
        self.trigger = Trigger(config)
        self.force = np.asarray(config.force_n, float)
        self.end_s: float | None = None

    def update(self, t_s: float, forces_n: np.ndarray, world: World) -> list[EventRecord]:
        """Start the push when triggered, stop it after duration_s."""
        out = []
        if self.trigger.check(t_s, forces_n):
            world.backend.add_object_force(self.force)
            self.end_s = t_s + self.config.duration_s
            out.append(EventRecord(t_s, "push_object.start", 0, _vec("force_n", self.force)))
        if self.end_s is not None and t_s >= self.end_s - 1e-12:
            world.backend.add_object_force(-self.force)
            self.end_s = None
            out.append(EventRecord(t_s, "push_object.end", 0, _vec("force_n", self.force)))
        return out

    def quiet(self) -> list[Quiet]:
        """Until its trigger, then until its end."""
        return _quiet(self.trigger, self.end_s)


class WithdrawSupport:
    """Removes the object's support."""

    requires: type | None = WithdrawsSupport

    def __init__(self, config: WithdrawSupportConfig, ctx: object = None) -> None:
        self.trigger = Trigger(config)

    def update(self, t_s: float, forces_n: np.ndarray, world: World) -> list[EventRecord]:
        """Withdraw once triggered."""
        if not self.trigger.check(t_s, forces_n):
            return []
        world.backend.withdraw_support()
        return [EventRecord(t_s, "withdraw_support", 0, _vec("forces_n", forces_n))]

    def quiet(self) -> list[Quiet]:
        """Until its trigger."""
        return _quiet(self.trigger, None)


class SetObjectStiffness:
    """Changes the object's true stiffness."""

    requires: type | None = ChangesObjectStiffness

    def __init__(self, config: SetObjectStiffnessConfig, ctx: object = None) -> None:
        self.config = config
        self.trigger = Trigger(config)

    def update(self, t_s: float, forces_n: np.ndarray, world: World) -> list[EventRecord]:
        """Apply the new stiffness once triggered."""
        if not self.trigger.check(t_s, forces_n):
            return []
        world.backend.set_object_stiffness(self.config.stiffness_n_per_m)
        k = self.config.stiffness_n_per_m
        return [EventRecord(t_s, "set_object_stiffness", 0, {"stiffness_n_per_m": f"{k:g}"})]

    def quiet(self) -> list[Quiet]:
        """Until its trigger."""
        return _quiet(self.trigger, None)


class _Timed:
    """An event that starts on its trigger and, with a finite duration, ends by itself."""

    requires: type | None = None
    name = ""
    timed = False  # the config has a duration_s after which the effect ends

    def __init__(self, config: Any, ctx: object = None) -> None:
        self.config = config
        self.trigger = Trigger(config)
        self.end_s: float | None = None

    def begin(self, t_s: float, world: World) -> dict[str, str]:
        raise NotImplementedError

    def finish(self, t_s: float, world: World) -> None:
        """Undo what begin did (if the effect is temporary)."""

    def update(self, t_s: float, forces_n: np.ndarray, world: World) -> list[EventRecord]:
        """Start on the trigger, end after duration_s."""
        out = []
        if self.trigger.check(t_s, forces_n):
            values = self.begin(t_s, world)
            duration = self.config.duration_s if self.timed else math.inf
            self.end_s = t_s + duration if math.isfinite(duration) else None
            out.append(EventRecord(t_s, f"{self.name}.start", 1, values))
        if self.end_s is not None and t_s >= self.end_s - 1e-12:
            self.end_s = None
            self.finish(t_s, world)
            out.append(EventRecord(t_s, f"{self.name}.end", 0, {}))
        return out

    def quiet(self) -> list[Quiet]:
        """Until its trigger, then until its end."""
        return _quiet(self.trigger, self.end_s)


class SensorFault(_Timed):
    """Corrupts one robot's force samples (NaN, stuck, dropout, saturation, spike)."""

    name = "fault.sensor"
    timed = True

    def begin(self, t_s: float, world: World) -> dict[str, str]:
        c = self.config
        world.faults[c.robot].start(c.fault, t_s, c.duration_s, c.magnitude_n)
        return {
            "robot": c.robot,
            "fault": c.fault,
            "magnitude_n": f"{c.magnitude_n:g}",
            "duration_s": f"{c.duration_s:g}",
        }


class ContactLoss(_Timed):
    """Pulls the object out of the grasp."""

    name = "fault.contact_loss"
    requires: type | None = DisplacesObject

    def begin(self, t_s: float, world: World) -> dict[str, str]:
        world.backend.displace_object(np.asarray(self.config.offset_m, float))
        return _vec("offset_m", np.asarray(self.config.offset_m))


class TargetOffset(_Timed):
    """Shifts one robot's X_d (an unreachable target, a joint driven to its limit)."""

    name = "fault.target_offset"
    timed = True

    def begin(self, t_s: float, world: World) -> dict[str, str]:
        world.offsets[self.config.robot] += np.asarray(self.config.offset_m, float)
        return {"robot": self.config.robot, **_vec("offset_m", np.asarray(self.config.offset_m))}

    def finish(self, t_s: float, world: World) -> None:
        world.offsets[self.config.robot] -= np.asarray(self.config.offset_m, float)


class SetObjectFriction(_Timed):
    """Makes the object slippery."""

    name = "fault.object_friction"
    requires: type | None = ChangesObjectFriction

    def begin(self, t_s: float, world: World) -> dict[str, str]:
        world.backend.set_object_friction(self.config.friction)
        return {"friction": f"{self.config.friction:g}"}


def _vec(name: str, v: np.ndarray) -> dict[str, str]:
    return {name: "[" + ", ".join(f"{x:.6g}" for x in v) + "]"}
