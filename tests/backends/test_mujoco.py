"""The MuJoCo backend: the scene from the robots' files, contact stiffness in N/m in the grasp,
every object event, reproducibility, and the paper's experiments on a second engine."""

from __future__ import annotations

import numpy as np
import pytest

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT

STABLE = ROOT / "experiments" / "stable_grasp.yaml"
MUJOCO = "backend={type: mujoco}"
HALF_W = 0.025  # half the block's width along the grasp axis (m)


def _runtime(registries, *overrides: str):
    loaded = load_experiment(STABLE, registries, [MUJOCO, "recording.enabled=false", *overrides])
    return build(loaded, registries)


def _depths(runtime, window: slice) -> np.ndarray:
    """Each fingertip's penetration into the block face it presses (m), from the fingertip's
    leading point and the block's centre: (X - centre) . a + W/2."""
    h = runtime.history
    out = []
    for i, ch in enumerate(runtime.channels):
        rel = h.x[window, i] - h.object[window]
        out.append(rel @ ch.approach + HALF_W)
    return np.array(out).T


def _grasp(registries, k: float, mass: float, duration: float, events: str):
    return _runtime(
        registries,
        f"duration_s={duration}",
        f"object.stiffness_n_per_m={k}",
        f"object.mass_kg={mass}",
        f"events={events}",
    )


WITHDRAW = "{type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}"


@pytest.mark.parametrize("mass", [0.03, 0.05])
@pytest.mark.parametrize("k", [400.0, 800.0, 2000.0])
def test_grasp_force_over_penetration_is_the_stiffness(registries, k: float, mass: float) -> None:
    """Two fingers pinch a free block (its support withdrawn, gravity on): at rest, each
    fingertip's true force over its penetration into the block's face, both measured from the
    poses (not from the model's springs), is K_o within 5 %."""
    runtime = _grasp(registries, k, mass, 12.0, f"[{WITHDRAW}]")
    result = run(runtime)
    assert result.status == "completed", result.error
    assert any(e.name == "withdraw_support" for e in result.events)
    h = runtime.history
    last = slice(h.count - 1000, h.count)
    depth = _depths(runtime, last)
    force = h.force_true[last]
    assert np.all(depth > 0) and np.all(force > 0.5)
    ratio = force.mean(axis=0) / depth.mean(axis=0)
    print(k, mass, ratio)
    assert ratio == pytest.approx([k, k], rel=0.05), ratio
    assert h.object[h.count - 1, 2] > 0.095  # held: it did not fall


def test_stiffness_change_event_changes_force_over_penetration(registries) -> None:
    """After `set_object_stiffness` (800 -> 2000 N/m) mid-grasp, the ratio is the new K_o."""
    change = "{type: set_object_stiffness, t_s: 9.0, stiffness_n_per_m: 2000}"
    runtime = _grasp(registries, 800.0, 0.03, 16.0, f"[{WITHDRAW}, {change}]")
    result = run(runtime)
    assert result.status == "completed", result.error
    h = runtime.history
    for window, k in ((slice(8000, 9000), 800.0), (slice(h.count - 1000, h.count), 2000.0)):
        ratio = h.force_true[window].mean(axis=0) / _depths(runtime, window).mean(axis=0)
        assert ratio == pytest.approx([k, k], rel=0.05), (k, ratio)
