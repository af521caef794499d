"""Events: triggers at a time or on a force condition, each acting once through its capability."""

from __future__ import annotations

import numpy as np

from coopgrasp.config.components import PushObjectConfig, WithdrawSupportConfig
from coopgrasp.core.protocols import PushesObject, WithdrawsSupport
from coopgrasp.pipeline.events import PushObject, Trigger, WithdrawSupport, World


class _Recorder:
    """A backend that only notes what it was asked (the capabilities, by their methods)."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def add_object_force(self, force_n) -> None:
        self.calls.append(("push", tuple(force_n)))

    def withdraw_support(self) -> None:
        self.calls.append(("withdraw",))


def test_a_timed_trigger_fires_once_at_its_tick() -> None:
    trig = Trigger(PushObjectConfig(type="push_object", t_s=0.5, force_n=[1, 0, 0], duration_s=0.1))
    fired = [trig.check(k * 0.001, np.zeros(2)) for k in range(1000)]
    assert fired.count(True) == 1 and fired.index(True) == 500


def test_a_force_trigger_needs_every_force_above_for_its_hold_time() -> None:
    cfg = WithdrawSupportConfig(
        type="withdraw_support", when={"all_forces_above_n": 0.8, "hold_s": 0.01}
    )
    trig = Trigger(cfg)
    forces = [np.array([0.9, 0.5])] * 20 + [np.array([0.9, 0.9])] * 20
    fired = [trig.check(k * 0.001, f) for k, f in enumerate(forces)]
    assert fired.count(True) == 1 and fired.index(True) == 30  # 20 + 10 ticks held


def test_push_starts_and_ends_through_the_capability() -> None:
    backend = _Recorder()
    assert isinstance(backend, PushesObject) and isinstance(backend, WithdrawsSupport)
    world = World(backend, {}, {})
    push = PushObject(
        PushObjectConfig(type="push_object", t_s=0.1, force_n=[-0.6, 0, 0], duration_s=0.05)
    )
    assert push.requires is PushesObject
    records = []
    for k in range(300):
        records += push.update(k * 0.001, np.zeros(2), world)
    assert [r.name for r in records] == ["push_object.start", "push_object.end"]
    assert records[0].t_s == 0.1 and abs(records[1].t_s - 0.15) < 1e-9
    assert backend.calls == [("push", (-0.6, 0.0, 0.0)), ("push", (0.6, -0.0, -0.0))]
    withdraw = WithdrawSupport(WithdrawSupportConfig(type="withdraw_support", t_s=0.0))
    assert withdraw.requires is WithdrawsSupport
    assert [r.name for r in withdraw.update(0.0, np.zeros(2), world)] == ["withdraw_support"]
