"""Over-force is the supervisor's to see, not the simulation's (issue 24, item 6): the calibrated
FlexiForce read at most 8.33 N while the supervisor's saturation limit sat at 0.95 x the raw
10 N and max_force_n at 10 N, so a 20 N push or a block ten times as stiff squeezed the block
to 10-23 N and only the simulation's truth check (which a real robot does not have) said so.
Here the truth check is off (`truth.enabled=false`) and the supervisor alone must stop it."""

from __future__ import annotations

import numpy as np
import pytest

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT

STABLE = ROOT / "experiments" / "stable_grasp.yaml"
SUPPORT = "{type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}"

CASES = {
    "20 N push": [
        "duration_s=14",
        f"events=[{SUPPORT}, {{type: push_object, t_s: 11.0, force_n: [-20.0, 0, 0],"
        " duration_s: 0.4}]",
    ],
    "K_o x 10": ["duration_s=12", "object.stiffness_n_per_m=8000"],
    "K_o x 20": ["duration_s=12", "object.stiffness_n_per_m=16000"],
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_the_supervisor_sees_every_over_force_with_the_truth_check_off(registries, case) -> None:
    """Every true force above max_force_n is followed, within a few time constants of the
    sensor's 30 Hz low-pass (5.3 ms), by the supervisor's own stop on what it measured. The
    first-contact overshoot on a block ten times as stiff peaks at ~8.9 N true (no over-force:
    the reading follows it past the old 8.33 N ceiling); twenty times as stiff, it passes the
    limit and is stopped."""
    over = ["truth.enabled=false", *CASES[case]]
    runtime = build(load_experiment(STABLE, registries, over), registries)
    result = run(runtime)
    assert not [e for e in result.events if e.name.startswith("truth.")]
    limit = runtime.experiment.safety.max_force_n
    rate = runtime.experiment.rate_hz
    stops = [e for e in result.events if e.name == "safety.safe_stop"]
    end = int(round(stops[0].t_s * rate)) if stops else runtime.experiment.n_ticks - 1
    true = np.nan_to_num(runtime.history.force_true[: end + 1]).max(axis=1)
    measured = np.nan_to_num(runtime.history.force[: end + 1]).max(axis=1)
    over_at = np.flatnonzero(true > limit)
    if case == "K_o x 10":
        assert result.status == "completed" and not over_at.size
        assert measured.max() > 8.5 and measured.max() == pytest.approx(true.max(), rel=0.1)
        return
    assert result.status == "safe_stop" and stops, [e.name for e in result.events]
    assert stops[0].values["code"] in ("force.over_limit", "force.saturated")
    assert measured.max() >= min(limit, 0.95 * min(ch.sensor.range_n for ch in runtime.channels))
    if over_at.size:  # stopped soon after the block first felt more than the limit
        assert (end - over_at[0]) / rate < 0.02
