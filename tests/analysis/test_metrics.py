"""Run metrics: times from the integer tick stamps, numbers rounded to what they resolve, and a
safe-stopped run judged by what happened before its stop."""

from __future__ import annotations

import numpy as np
import pytest

from coopgrasp.analysis.metrics import compute_metrics, rounded, tick_decimals
from coopgrasp.config.load import load_experiment
from coopgrasp.core.records import EventRecord
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT


class _Run:
    """The arrays compute_metrics reads, for one robot whose force steps up at tick 1817."""

    def __init__(self, n: int = 4000, rate_hz: float = 1000.0) -> None:
        self.count = n
        self.robot_names = ["finger"]
        self.t_ns = np.arange(n, dtype=np.int64) * int(1e9 / rate_hz)
        self.force = np.where(np.arange(n) >= 1817, 1.0, 0.0)[:, None]
        self.force_ref = np.ones((n, 1))
        self.force_true = self.force.copy()
        self.object = np.zeros((n, 3))
        self.object_quat = None  # no orientation logged (as a log read back from hardware)
        self.separation = None

    @property
    def t_s(self) -> np.ndarray:
        return self.t_ns * 1e-9  # how History computes it: 1817 ms -> 1.8170000000000002


def test_times_come_from_the_tick_stamps_exactly() -> None:
    run = _Run()
    assert run.t_s[1817] != 1.817  # the trap the metrics avoid
    m = compute_metrics(run, [EventRecord(2.5, "withdraw_support", 0, {})], None)
    assert m.forces[0].first_contact_s == 1.817
    assert m.forces[0].settling_time_s == 1.817
    assert repr(m.forces[0].first_contact_s) == "1.817"


def test_rounding_follows_the_unit_of_each_field() -> None:
    doc = {
        "settling_time_s": 10.587000000000001,
        "recovery_s": [0.5430000000001, None],
        "peak_force_n": 3.929612345,
        "final_separation_m": 0.04749123456,
        "slip_mm": 0.123456,
        "overshoot_percent": 241.23456,
        "robot": "parallel",
        "count": 7,
        "events": [{"t_s": 2.4100000000000001, "values": {"force_n": "[-0.6, 0, 0]"}}],
        "nan_s": float("nan"),
    }
    out = rounded(doc, 0.001)
    assert out["settling_time_s"] == 10.587 and out["recovery_s"] == [0.543, None]
    assert out["peak_force_n"] == 3.9296 and out["final_separation_m"] == 0.047491
    assert out["slip_mm"] == 0.123 and out["overshoot_percent"] == 241.2
    assert out["robot"] == "parallel" and out["count"] == 7
    assert out["events"][0] == {"t_s": 2.41, "values": {"force_n": "[-0.6, 0, 0]"}}
    assert np.isnan(out["nan_s"])
    assert tick_decimals(0.001) == 3 and tick_decimals(0.002) == 3 and tick_decimals(1e-4) == 4
    assert tick_decimals(0.01) == 2 and tick_decimals(1 / 300) == 3


def test_a_stop_inside_the_steady_window_is_judged_by_the_grasp_before_it(registries) -> None:
    """The forces held 1 N until a NaN at 12 s stopped the run and released the grip: the
    summary says the grasp held, with the steady window and the final force before the stop
    (it used to say "NOT held", judging the release)."""
    overrides = [
        "duration_s=16",
        "events=[{type: sensor_fault, robot: serial, fault: nan, t_s: 12}]",
    ]
    runtime = build(
        load_experiment(ROOT / "experiments" / "ideal_grasp.yaml", registries, overrides),
        registries,
    )
    result = run(runtime)
    assert result.status == "safe_stop"
    h = runtime.history
    assert h.force_true[h.count - 1].max() < 0.05  # released at the end
    m = compute_metrics(h, result.events, runtime.grasp_width_m)
    assert m.stopped_s == pytest.approx(12.0)
    assert m.grasp_held
    assert m.steady_window_s == pytest.approx((10.0, 12.0), abs=0.002)
    for f in m.forces:
        assert f.final_force_n == pytest.approx(1.0, abs=0.05)  # settled: within 5 %
        assert abs(f.steady_state_error_n) < 0.05
    # without a stop, the same numbers come from the whole run
    plain = compute_metrics(h, [e for e in result.events if e.name != "safety.safe_stop"], None)
    assert plain.stopped_s is None and not plain.grasp_held
