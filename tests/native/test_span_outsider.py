"""Spans tried from the outside (written without reading the span code): inputs the authors'
tests do not use, each run with spans and again without, compared to the bit (every History
column, every event with its values, status, error and tick count), and spans must really run
(their tick counter) so that a silent fallback cannot pass."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coopgrasp import native
from coopgrasp.analysis.report import write_report
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.recording.reader import read_log
from tests.conftest import ROOT
from tests.native.test_span import COLUMNS as SPAN_COLUMNS
from tests.native.test_span import PER_ROBOT

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())

COLUMNS = SPAN_COLUMNS[1:]  # every History column but wall_ns (a wall clock)
WITHDRAW = "{type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}"
PUSH = "{type: push_object, t_s: 4.5, force_n: [-0.6, 0.0, 0.0], duration_s: 0.4}"


def _events(*events: str) -> str:
    return "events=[" + ", ".join(events) + "]"


def _run(registries, name, overrides, backend, spans, ring=False, log_path=None):
    loaded = load_experiment(ROOT / "experiments" / f"{name}.yaml", registries, overrides, backend)
    runtime = build(loaded, registries, ring=ring)
    runtime.spans = spans
    return runtime, run(runtime, log_path=log_path)


def _same(registries, name, *overrides, backend="mujoco", ring=False, min_span_ticks=1):
    """Both runs; asserts they are one run and that spans ran; returns the spans run."""
    a = _run(registries, name, list(overrides), backend, True, ring)
    b = _run(registries, name, list(overrides), backend, False, ring)
    (ra, resa), (rb, resb) = a, b
    assert (resa.status, resa.error, resa.ticks) == (resb.status, resb.error, resb.ticks)
    ea = [(e.t_s, e.name, e.level, e.values) for e in resa.events]
    assert ea == [(e.t_s, e.name, e.level, e.values) for e in resb.events]
    ha, hb = ra.history, rb.history
    assert ha.count == hb.count
    for column in COLUMNS:
        assert np.array_equal(getattr(ha, column), getattr(hb, column), equal_nan=True), column
    for column in PER_ROBOT:
        for x, y in zip(getattr(ha, column), getattr(hb, column), strict=True):
            assert np.array_equal(x, y, equal_nan=True), column
    assert rb.span is None
    assert ra.span is not None and ra.span.ticks >= min_span_ticks
    return a


def _quantised_min_force(registries) -> float:
    """A measured value the FlexiForce's ADC gives again and again in stable_grasp's hold (the
    smaller of the two forces, as "every force above" sees it): a `when:` threshold that the
    forces meet exactly, so `>` and `>=` differ. The most frequent such level below the
    median, so the forces are above it for most of the hold (a `hold_s` can be met too)."""
    runtime, _ = _run(registries, "stable_grasp", ["duration_s=5", "events=[]"], "mujoco", True)
    low = runtime.history.force[2500 : runtime.history.count].min(axis=1)
    values, counts = np.unique(low, return_counts=True)
    below = values < np.median(low)
    return float(values[below][np.argmax(counts[below])])


@pytest.mark.slow
@pytest.mark.parametrize("hold_s", [0.0, 0.001, 0.0015])
def test_a_when_threshold_met_exactly_by_a_quantised_reading(registries, hold_s) -> None:
    threshold = _quantised_min_force(registries)
    when = f"when: {{all_forces_above_n: {threshold!r}, hold_s: {hold_s}}}"
    events = _events(
        f"{{type: withdraw_support, {when}}}",
        f"{{type: push_object, force_n: [0.2, 0, 0], duration_s: 0.05, {when}}}",
    )
    _, result = _same(registries, "stable_grasp", "duration_s=6", events, min_span_ticks=4000)
    assert "withdraw_support" in [e.name for e in result.events]


@pytest.mark.slow
def test_events_at_the_first_tick_at_the_last_and_many_at_one_tick(registries) -> None:
    many = ["{type: push_object, force_n: [0.05, 0, 0], duration_s: 0.1, t_s: 3.5}"] * 5
    events = _events(
        "{type: set_object_stiffness, stiffness_n_per_m: 900, t_s: 0}",
        "{type: push_object, force_n: [0.1, 0, 0], duration_s: 0.001, t_s: 0}",
        *many,
        "{type: withdraw_support, t_s: 3.5}",
        "{type: sensor_fault, robot: serial, fault: spike, magnitude_n: 0.2, duration_s: 0.001,"
        " t_s: 3.5}",
        "{type: push_object, force_n: [0.5, 0, 0], duration_s: 1, t_s: 4.999}",
        "{type: sensor_fault, robot: parallel, fault: nan, t_s: 4.999}",
    )
    _, result = _same(registries, "stable_grasp", "duration_s=5", events, min_span_ticks=4000)
    assert result.status == "safe_stop" and "force.not_finite" in result.error


@pytest.mark.slow
@pytest.mark.parametrize(
    ("rate_hz", "time_step_s"), [(2000, 0.00025), (3000, 1 / 3000), (1000, 0.0001), (250, 0.0005)]
)
def test_several_physics_steps_a_tick_and_other_rates(registries, rate_hz, time_step_s) -> None:
    backend = f"backend={{type: mujoco, time_step_s: {time_step_s!r}}}"
    over = ("duration_s=6", f"rate_hz={rate_hz}", backend, _events(WITHDRAW, PUSH))
    _same(registries, "stable_grasp", *over, backend=None)  # (250 Hz: a safe stop early on)


@pytest.mark.parametrize("duration_s", ["0.002", "0.0015", "0.251", "0.625"])
@pytest.mark.parametrize(
    ("name", "backend"),
    [("ideal_grasp", None), pytest.param("stable_grasp", "mujoco", marks=pytest.mark.slow)],
)
def test_runs_of_a_few_ticks_and_of_two_and_a_half_flush_periods(
    registries, duration_s, name, backend
) -> None:
    _same(registries, name, f"duration_s={duration_s}", backend=backend)


@pytest.mark.slow
def test_a_flush_every_tick_and_a_ring_shorter_than_a_flush(registries) -> None:
    over = ("duration_s=3", "recording.flush_period_s=0.001", _events(WITHDRAW, PUSH))
    runtime, _ = _same(registries, "stable_grasp", *over, min_span_ticks=2900)
    assert runtime.span.spans > 2900  # one tick a span
    ring = ("duration_s=6", "recording.history_s=0.01", _events(WITHDRAW, PUSH))
    _same(registries, "stable_grasp", *ring, ring=True, min_span_ticks=5000)


@pytest.mark.slow
def test_three_fingers_on_mujoco_through_events(registries) -> None:
    events = _events(
        "{type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.2}}",
        "{type: push_object, force_n: [0, 0.5, 0], duration_s: 0.3, t_s: 5}",
        "{type: sensor_fault, robot: f2, fault: spike, magnitude_n: 1, duration_s: 0.01, t_s: 6}",
        "{type: target_offset, robot: f3, offset_m: [0, 0, 0.01], duration_s: 0.2, t_s: 6.5}",
        "{type: contact_loss, t_s: 7.5}",
    )
    _same(registries, "three_finger", "duration_s=8", events, min_span_ticks=7000)


@pytest.mark.slow
def test_a_sensor_with_latency_through_a_dropout(registries) -> None:
    events = _events(
        WITHDRAW,
        PUSH,
        "{type: sensor_fault, robot: serial, fault: dropout, duration_s: 0.02, t_s: 5.2}",
    )
    over = ("duration_s=6", "robots.serial.sensor.latency_s=0.003", events)
    _same(registries, "stable_grasp", *over, min_span_ticks=5000)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["mujoco", None])
def test_an_offset_clamped_most_of_the_run(registries, backend) -> None:
    """A tiny max_offset_m: the supervisor clamps X_r tick after tick (robots hand ticks back),
    and a robot's own stricter limits."""
    name = "stable_grasp" if backend else "ideal_grasp"
    _same(registries, name, "duration_s=6", "safety.max_offset_m=0.001", backend=backend)
    own = "robots.serial.safety={max_offset_m: 0.002, max_step_m: 0.0001}"
    _same(registries, name, "duration_s=6", own, backend=backend)


@pytest.mark.slow
def test_mujoco_diverging_inside_a_span(registries, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warning to ./MUJOCO_LOG.TXT
    backend = "backend={type: mujoco, solver_iterations: 1, noslip_iterations: 0}"
    runtime, result = _same(registries, "stable_grasp", "duration_s=3", backend, backend=None)
    assert result.status == "failed" and "diverged" in result.error
    assert runtime.span.stops.get("diverged", 0) == 1


@pytest.mark.slow
def test_the_logs_with_and_without_spans_read_and_report_the_same(registries, tmp_path) -> None:
    over = ["duration_s=6", _events(WITHDRAW, PUSH)]
    figures = {}
    for spans in (True, False):
        log = tmp_path / f"spans-{spans}.mcap"
        runtime, result = _run(registries, "stable_grasp", over, "mujoco", spans, log_path=log)
        assert result.status == "completed"
        data = read_log(log)
        write_report(data, tmp_path / f"report-{spans}")
        metrics = json.loads((tmp_path / f"report-{spans}" / "metrics.json").read_text())
        metrics.pop("log", None)
        figures[spans] = (data, metrics)
    (a, ma), (b, mb) = figures[True], figures[False]
    for name in ("t_s", "force", "force_true", "force_ref", "x", "x_d", "x_c", "x_r", "object"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert a.events == b.events
    assert ma == mb
