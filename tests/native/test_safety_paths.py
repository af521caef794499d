"""Every safety decision is taken once in meaning (docs/native.md, "When Python decides"): the
compiled tick either implements a check of control/safety.py with the same state and
thresholds, or hands the tick back wherever the check could fire. These runs reach the checks
by natural faults (no SensorFaults injection, which always hands the tick to Python) and
require the same run on every path."""

from __future__ import annotations

import pytest

from coopgrasp import native
from tests.native.paths import assert_same_runs, run_paths, safety_events

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())

COARSE = "robots.serial.sensor={type: flexiforce_a201, adc_bits: 4, full_scale_n: 10}"


def test_a_reading_stuck_by_resolution_stops_every_path_at_the_same_tick(registries) -> None:
    """The outsider's case: ideal_grasp with a coarse 4-bit FlexiForce and no injected fault.
    The reading sits on one ADC level while X_r moves more than stuck_offset_m: sensor.stuck
    on the Python path, and (before the tick kept the reading's memory) never on the native
    one, which ran all its ticks."""
    runs = run_paths(registries, "ideal_grasp", ["duration_s=6", COARSE])
    assert_same_runs(runs)
    rt, res = runs["spans"]
    assert res.status == "safe_stop"
    assert safety_events(res) == [(2.257, "safety.safe_stop", "sensor.stuck")]
    ch = rt.channels[1].native
    assert ch.handed_back.get("stuck") == 1  # the check's tick went to Python, once
    assert rt.span.ticks > 2000  # and the ticks before it ran in spans


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["mujoco", "pybullet"])
def test_a_reading_stuck_by_resolution_stops_both_paths_in_physics(registries, backend) -> None:
    """stable_grasp with a 4-bit ADC on the serial finger (its calibrated reading stays on one
    level while X_r creeps 2 mm; about 3.07 s in): the same stop on every path, spans included
    on MuJoCo."""
    paths = ("python", "native", "spans") if backend == "mujoco" else ("python", "native")
    runs = run_paths(
        registries, "stable_grasp", ["duration_s=9", "robots.serial.sensor.adc_bits=4"], backend,
        paths,
    )  # fmt: skip
    assert_same_runs(runs)
    rt, res = runs[paths[-1]]
    assert res.status == "safe_stop"
    assert [code for _, _, code in safety_events(res)] == ["sensor.stuck"]
    assert rt.channels[1].native.handed_back.get("stuck") == 1
    if backend == "mujoco":
        assert rt.span.ticks > 2500  # of the 3070 ticks before the stop
