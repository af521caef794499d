"""The ideal-backend experiment: both forces settle to F_r = 1 N within 2 %."""

from __future__ import annotations

import pytest

from coopgrasp.analysis.summary import run_metrics
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT


def test_ideal_grasp_settles_both_forces_to_the_reference(registries) -> None:
    loaded = load_experiment(ROOT / "experiments" / "ideal_grasp.yaml", registries)
    exp = loaded.model
    assert exp.robots["parallel"].controller.gamma == 0.00022  # the paper's gains
    assert exp.robots["serial"].controller.gamma == 0.001
    runtime = build(loaded, registries)
    result = run(runtime)
    assert result.status == "completed"
    metrics = run_metrics(runtime, result)
    for m in metrics.forces:
        assert m.final_force_n == pytest.approx(1.0, abs=0.02)
        assert abs(m.steady_state_error_n) < 0.02
        assert m.settling_time_s is not None and m.settling_time_s < 24.0  # before the push
    # the pinch: the fingers end up closer than the block is wide
    assert metrics.final_separation_m < metrics.width_m
    assert [e.name for e in result.events] == ["push_object.start", "push_object.end"]


def test_same_seed_same_run(registries) -> None:
    def once():
        loaded = load_experiment(
            ROOT / "experiments" / "ideal_grasp.yaml", registries, ["duration_s=2"]
        )
        rt = build(loaded, registries)
        run(rt)
        return rt.history.force.copy()

    assert (once() == once()).all()
