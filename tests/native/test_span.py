"""Whole ticks in one compiled call (native/span.py, pipeline/span.py): a run with spans (on
MuJoCo or the ideal backend) is the same run without them, to the bit (every History column, every event at its tick, the
status), whatever happens in it: the shipped experiments, every kind of declared event and
fault at random times, a safe stop, a ring History; and spans really ran (their tick counter),
so a silent fallback to per-tick calls cannot pass."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coopgrasp import native
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.pipeline.span import why_no_span
from tests.conftest import ROOT

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())

COLUMNS = (
    "wall_ns",  # (compared only for being written: see _assert_same)
    "t_ns",
    "force",
    "force_true",
    "x",
    "x_d",
    "x_c",
    "x_r",
    "force_ref",
    "error",
    "object",
    "object_quat",
    "contact_normal",
    "contact_tangential",
    "gap",
    "separation",
)
PER_ROBOT = ("q", "dq", "tau", "q_d")


def _run(
    registries,
    name: str,
    *overrides: str,
    spans: bool = True,
    ring: bool = False,
    backend: str | None = "mujoco",
):
    path = ROOT / "experiments" / f"{name}.yaml"
    loaded = load_experiment(path, registries, list(overrides), backend)
    runtime = build(loaded, registries, ring=ring)
    runtime.spans = spans
    return runtime, run(runtime)


def _assert_same(with_spans, without) -> None:
    (ra, a), (rb, b) = with_spans, without
    assert (a.status, a.error, a.ticks) == (b.status, b.error, b.ticks)
    events = [[(e.t_s, e.name, e.level, e.values) for e in r.events] for r in (a, b)]
    assert events[0] == events[1]
    ha, hb = ra.history, rb.history
    assert ha.count == hb.count
    for name in COLUMNS[1:]:
        assert np.array_equal(getattr(ha, name), getattr(hb, name), equal_nan=True), name
    for name in PER_ROBOT:
        for x, y in zip(getattr(ha, name), getattr(hb, name), strict=True):
            assert np.array_equal(x, y, equal_nan=True), name
    rows = min(ha.count, ha.rows)
    assert (ha.wall_ns[1:rows] > 0).all() and (ha.busy_ns[:rows] > 0).all()  # every tick timed
    assert rb.span is None


@pytest.mark.parametrize(
    ("name", "backend", "overrides", "first_event"),
    [
        # the support withdrawn once both forces hold above 0.8 N, the push moved into the run
        ("stable_grasp", "mujoco", ("duration_s=5.5", "events.1.t_s=4.6"), "withdraw_support"),
        ("transport", "mujoco", ("duration_s=9",), "withdraw_support"),  # carried
        ("ideal_grasp", None, ("duration_s=12", "events.0.t_s=9"), "push_object.start"),
        ("three_fingers_ideal", None, ("duration_s=12", "events.0.t_s=9"), "push_object.start"),
    ],
)
def test_spans_change_nothing_in_the_shipped_experiments(
    registries, name, backend, overrides, first_event
) -> None:
    a = _run(registries, name, *overrides, backend=backend)
    _assert_same(a, _run(registries, name, *overrides, spans=False, backend=backend))
    runtime, result = a
    assert runtime.span.ticks > 0.95 * result.ticks  # really in spans
    assert runtime.span.stops.get("event", 0) >= 1  # it stopped for the events, and the truth
    assert runtime.span.stops.get("truth", 0) >= 1  # check's changes of state
    assert all(ch.native.python_ticks == 0 for ch in runtime.channels)
    assert [e.name for e in result.events][:1] == [first_event]


TEMPLATES = [
    "{type: sensor_fault, robot: %s, fault: nan, duration_s: 0.05, t_s: %s}",
    "{type: sensor_fault, robot: %s, fault: stuck, duration_s: 0.2, t_s: %s}",
    "{type: sensor_fault, robot: %s, fault: dropout, duration_s: 0.1, t_s: %s}",
    "{type: sensor_fault, robot: %s, fault: spike, magnitude_n: 3.0, duration_s: 0.01, t_s: %s}",
    "{type: sensor_fault, robot: %s, fault: saturation, duration_s: 0.02, t_s: %s}",
    "{type: target_offset, robot: %s, offset_m: [0.0, 0.0, 0.004], duration_s: 0.3, t_s: %s}",
    "{type: target_offset, robot: %s, offset_m: [0.0, 0.5, 0.0], t_s: %s}",
    "{type: push_object, force_n: [0.3, 0.0, 0.2], duration_s: 0.25, t_s: %s%s}",
    "{type: set_object_stiffness, stiffness_n_per_m: 500.0, t_s: %s%s}",
    "{type: set_object_friction, friction: 0.3, t_s: %s%s}",
    "{type: contact_loss, offset_m: [0.0, 0.0, 0.02], t_s: %s%s}",
]
EVENTS = st.sampled_from(TEMPLATES)


def _event(template: str, robot: str, t_s: float) -> str:
    if "%s%s" in template:  # no robot
        return template % (f"{t_s:.3f}", "")
    return template % (robot, f"{t_s:.3f}")


def _faults_case(
    registries, events: list[str], duration_s: float = 6.0, name: str = "stable_grasp"
):
    """Both runs of an experiment (stable_grasp on MuJoCo, or one on its own backend) with
    these events; the run with spans."""
    overrides = (f"duration_s={duration_s}", "events=[" + ", ".join(events) + "]")
    backend = "mujoco" if name == "stable_grasp" else None
    a = _run(registries, name, *overrides, backend=backend)
    _assert_same(a, _run(registries, name, *overrides, spans=False, backend=backend))
    return a


def test_spans_change_nothing_through_every_kind_of_fault(registries) -> None:
    """One run through every kind of event and fault, each recovered from, then a NaN that
    stops it safely; spans resume between them."""
    events = [
        "{type: set_object_stiffness, stiffness_n_per_m: 500.0, t_s: 3.2}",
        "{type: push_object, force_n: [0.3, 0.0, 0.2], duration_s: 0.25, t_s: 3.4}",
        "{type: target_offset, robot: parallel, offset_m: [0.0, 0.0, 0.004], duration_s: 0.3,"
        " t_s: 3.7}",
        "{type: sensor_fault, robot: serial, fault: dropout, duration_s: 0.02, t_s: 4.05}",
        "{type: sensor_fault, robot: parallel, fault: spike, magnitude_n: 1.5, duration_s: 0.01,"
        " t_s: 4.25}",
        "{type: sensor_fault, robot: serial, fault: stuck, duration_s: 0.05, t_s: 4.45}",
        "{type: set_object_friction, friction: 0.3, t_s: 4.6}",
        "{type: contact_loss, offset_m: [0.0, 0.0, 0.003], t_s: 4.8}",
        "{type: sensor_fault, robot: parallel, fault: nan, t_s: 5.3}",
    ]
    runtime, result = _faults_case(registries, events)
    names = [e.name for e in result.events]
    for name in (
        "set_object_stiffness",
        "push_object.end",
        "fault.target_offset.end",
        "fault.sensor.end",
        "fault.object_friction.start",
        "fault.contact_loss.start",
    ):
        assert name in names, name  # fmt: skip
    assert result.status == "safe_stop" and "force.not_finite" in result.error
    assert names.index("safety.safe_stop") > names.index("fault.contact_loss.start")
    assert runtime.span.spans >= 10 and runtime.span.stops["event"] >= 9
    assert all(ch.native.python_ticks > 0 for ch in runtime.channels)  # faults ran in Python


def test_spans_change_nothing_through_faults_on_the_ideal_backend(registries) -> None:
    events = [
        "{type: set_object_stiffness, stiffness_n_per_m: 500.0, t_s: 4.0}",
        "{type: sensor_fault, robot: serial, fault: dropout, duration_s: 0.02, t_s: 4.5}",
        "{type: target_offset, robot: parallel, offset_m: [0.001, 0.0, 0.0], duration_s: 0.3,"
        " t_s: 5.0}",
        "{type: sensor_fault, robot: parallel, fault: stuck, duration_s: 0.05, t_s: 5.5}",
        "{type: push_object, force_n: [0.3, 0.0, 0.0], duration_s: 0.2, t_s: 6.0}",
        "{type: contact_loss, offset_m: [0.0, 0.0, 0.1], t_s: 7.0}",
    ]
    runtime, result = _faults_case(registries, events, 8.0, "ideal_grasp")
    names = [e.name for e in result.events]
    assert "fault.contact_loss.start" in names and "fault.sensor.end" in names
    assert runtime.span.spans >= 6 and all(ch.native.python_ticks for ch in runtime.channels)


@pytest.mark.slow
@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.lists(
        st.tuples(EVENTS, st.sampled_from(["parallel", "serial"]), st.floats(0.5, 4.9)),
        min_size=1,
        max_size=5,
    )
)
def test_spans_change_nothing_under_random_fault_sequences(registries, cases) -> None:
    _faults_case(registries, [_event(t, robot, at) for t, robot, at in cases], 5.0)


@pytest.mark.slow
@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.lists(
        st.tuples(
            st.sampled_from([t for t in TEMPLATES if "friction" not in t]),  # not in the model
            st.sampled_from(["parallel", "serial"]),
            st.floats(0.5, 7.9),
        ),
        min_size=1,
        max_size=6,
    )
)
def test_spans_change_nothing_under_random_faults_on_the_ideal_backend(registries, cases) -> None:
    _faults_case(registries, [_event(t, robot, at) for t, robot, at in cases], 8.0, "ideal_grasp")


@pytest.mark.slow
def test_a_ring_history_with_spans_is_the_same_ring(registries) -> None:
    over = ("duration_s=9", "recording.history_s=1.0")
    a = _run(registries, "stable_grasp", *over, ring=True)
    assert a[0].history.ring and a[0].history.rows < a[1].ticks
    _assert_same(a, _run(registries, "stable_grasp", *over, ring=True, spans=False))


def test_where_spans_cannot_run_the_loop_says_why(registries) -> None:
    def runtime(*overrides: str, backend: str = "mujoco", use_native: bool = True):
        path = ROOT / "experiments" / "stable_grasp.yaml"
        loaded = load_experiment(path, registries, ["duration_s=1", *overrides], backend)
        return build(loaded, registries, native=use_native)

    assert why_no_span(runtime()) == ""
    assert "stepped from Python" in why_no_span(runtime(backend="pybullet"))
    ideal = load_experiment(ROOT / "experiments" / "ideal_grasp.yaml", registries, [], None)
    assert why_no_span(build(ideal, registries)) == ""
    assert "Python components" in why_no_span(runtime(use_native=False))
    off = runtime()
    off.spans = False
    assert "off" in why_no_span(off)


def test_a_mujoco_error_in_a_span_fails_the_run_as_it_does_tick_by_tick(
    registries, tmp_path, monkeypatch
) -> None:
    """MuJoCo's own error (here an unknown solver, set between two spans once the grasp is
    under way) ends the run as a failure naming it, at the same tick, instead of MuJoCo's
    default (exit)."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT where it runs

    def failing(spans: bool):
        path = ROOT / "experiments" / "stable_grasp.yaml"
        loaded = load_experiment(path, registries, ["duration_s=3"], "mujoco")
        runtime = build(loaded, registries)
        runtime.spans = spans
        options = runtime.backend.model.opt

        def rows(history, upto: int, events) -> None:  # after the flush at tick 1500
            if upto == 1500:
                options.solver = 99

        return runtime, run(runtime, rows=rows)

    a, b = failing(True), failing(False)
    assert a[1].status == "failed"
    assert a[1].error == "FatalError: mj_fwdConstraint: unknown solver type 99"
    assert (a[1].status, a[1].error, a[1].ticks) == (b[1].status, b[1].error, b[1].ticks)
    assert a[1].ticks == 1501 and a[0].span.stops == {"mujoco_error": 1} | a[0].span.stops
