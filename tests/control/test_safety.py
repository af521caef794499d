"""The supervisor's checks, and a property: no input sequence yields a bad command."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopgrasp.config.components import OptimalAdmittanceConfig
from coopgrasp.config.schema import SafetyConfig
from coopgrasp.control.admittance import OptimalAdmittance
from coopgrasp.control.safety import (
    Action,
    SupervisedRobot,
    Supervisor,
    check_force,
    check_joints,
    check_stuck,
    limit_command,
)
from coopgrasp.core.setup import ComponentContext

LIM = SafetyConfig(
    max_force_n=10.0,
    max_offset_m=0.005,
    max_step_m=0.001,
    workspace_min_m=(-0.1, 0.2, 0.0),
    workspace_max_m=(0.1, 0.3, 0.2),
)


def test_check_force_actions() -> None:
    assert check_force(LIM, 1.0, 0.0, 100.0).action == Action.OK
    assert check_force(LIM, math.nan, 0.0, 100.0).code == "force.not_finite"
    assert check_force(LIM, math.inf, 0.0, 100.0).code == "force.not_finite"
    assert check_force(LIM, 10.5, 0.0, 100.0).code == "force.over_limit"
    assert check_force(LIM, 9.6, 0.0, 10.0).code == "force.saturated"
    # a force sensor reads no pull: below zero by more than its noise bound it is broken
    assert check_force(LIM, -0.04, 0.0, 100.0).action == Action.OK
    assert check_force(LIM, -0.06, 0.0, 100.0).code == "force.negative"
    assert check_force(LIM, -50.0, 0.0, 100.0).action == Action.SAFE_STOP
    assert check_force(LIM, 1.0, 0.01, 100.0).action == Action.HOLD
    assert check_force(LIM, 1.0, 0.06, 100.0).action == Action.SAFE_STOP


def test_limit_command_clamps_steps_and_the_box() -> None:
    prev = np.array([0.0, 0.25, 0.1])
    out, d = limit_command(LIM, prev + [0.01, 0, 0], prev)
    assert d.code == "command.step" and np.linalg.norm(out - prev) <= LIM.max_step_m + 1e-15
    out, d = limit_command(
        LIM, np.array([0.0995, 0.25, 0.1]) + [0.001, 0, 0], np.array([0.0995, 0.25, 0.1])
    )
    assert d.code == "command.workspace" and out[0] == 0.1
    out, d = limit_command(LIM, np.array([math.nan, 0, 0]), prev)
    assert d.action == Action.SAFE_STOP and np.array_equal(out, prev)


def test_check_joints() -> None:
    lo, hi, v = np.array([-1.0, -1.0]), np.array([1.0, 1.0]), np.array([2.0, 2.0])
    assert check_joints(LIM, np.array([0.0, 0.5]), np.zeros(2), lo, hi, v).action == Action.OK
    assert (
        check_joints(LIM, np.array([0.0, 0.995]), np.zeros(2), lo, hi, v).code
        == "joint.position[1]"
    )
    assert (
        check_joints(LIM, np.zeros(2), np.array([0.0, -2.5]), lo, hi, v).code == "joint.velocity[1]"
    )
    # named joints, and the bound that was crossed (the margin inside the URDF's limit), also
    # for a range that does not span 0
    lo2, hi2 = np.array([0.2, 0.5]), np.array([1.0, 1.5])
    d = check_joints(LIM, np.array([0.5, 0.5]), np.zeros(2), lo2, hi2, v, ("elbow", "wrist"))
    assert d.code == "joint.position[wrist]"
    assert d.limit == pytest.approx(0.5 + LIM.joint_margin_rad)
    d = check_joints(LIM, np.array([0.999, 1.0]), np.zeros(2), lo2, hi2, v, ("elbow", "wrist"))
    assert d.code == "joint.position[elbow]" and d.limit == pytest.approx(
        1.0 - LIM.joint_margin_rad
    )


def _robot(name: str, lim: SafetyConfig, x0: np.ndarray) -> SupervisedRobot:
    return SupervisedRobot(name, lim, np.array([1.0, 0.0, 0.0]), 10.0, x0.copy(), x0.copy())


forces = st.one_of(
    st.floats(0.0, 5.0),
    st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 9.9, 10.1, 1e9]),
)


@settings(max_examples=200, deadline=None)
@given(
    seq=st.lists(
        st.tuples(forces, st.sampled_from([0.0, 0.0, 0.0, 0.01, 0.2])), min_size=1, max_size=300
    ),
    start=st.floats(-0.2, 0.2),
)
def test_no_force_sequence_gives_a_non_finite_or_out_of_limit_command(seq, start) -> None:
    x0 = np.array([start * 0.4, 0.25, 0.1])
    sup = Supervisor([_robot("r", LIM, x0)])
    position = sup.robots[0].position_m
    ctrl = OptimalAdmittance(
        OptimalAdmittanceConfig(type="optimal_admittance", gamma=0.01, alpha=0.1),
        ComponentContext("r", (), 0.001, np.random.default_rng(0), safety=LIM),
    )
    x_d = np.array([0.0, 0.25, 0.1])
    previous = sup.state[0].previous.copy()
    x_c = np.zeros(3)
    for k, (force, age) in enumerate(seq):
        t = k * 0.001
        raw = ctrl.step(force, 0.001) if sup.sense(0, t, force, age) else None
        sup.command(0, t, raw, ctrl.clamped, x_d, x_c)
        offset = sup.offset_m(0)
        assert math.isfinite(offset) and abs(offset) <= LIM.max_offset_m
        assert np.all(np.isfinite(x_c))
        assert np.linalg.norm(x_c - previous) <= LIM.max_step_m + 1e-12 or sup.stopped
        if not sup.stopped:
            assert np.all(x_c >= np.array(LIM.workspace_min_m) - 1e-12)
            assert np.all(x_c <= np.array(LIM.workspace_max_m) + 1e-12)
        previous = x_c.copy()
        position[:] = x_c
    bad = [
        f
        for f, _ in seq
        if not (math.isfinite(f) and -LIM.negative_force_n <= f <= LIM.max_force_n and f < 9.5)
    ]
    if bad:
        assert sup.stopped


def test_overruns_stop_at_the_limit_and_a_link_fault_at_once() -> None:
    lim = SafetyConfig(max_consecutive_overruns=5)
    x0 = np.zeros(3)
    sup = Supervisor([_robot("a", lim, x0)])
    for n in range(1, 5):
        sup.overruns(0.01 * n, n)
    assert not sup.stopped
    sup.overruns(0.05, 5)
    assert sup.stopped and sup.stopped_at == 0.05
    assert "missed 5 deadlines in a row" in sup.stop_reason
    assert sup.events[-1].values["code"] == "loop.overruns"

    sup = Supervisor([_robot("b", lim, x0)])
    sup.link(0, 1.25, "link.disconnected", "/dev/ttyX: the device is gone")
    assert sup.stopped and sup.stop_reason == "b: /dev/ttyX: the device is gone"
    assert sup.events[-1].values["message"] == "b: /dev/ttyX: the device is gone"


def test_check_stuck_needs_time_movement_and_a_reading_above_zero() -> None:
    lim = SafetyConfig(stuck_offset_m=0.002, stuck_time_s=0.1)
    assert check_stuck(lim, 1.0, 0.2, 0.003).code == "sensor.stuck"
    assert check_stuck(lim, 1.0, 0.2, -0.003).code == "sensor.stuck"  # either direction
    assert check_stuck(lim, 1.0, 0.05, 0.003).action == Action.OK  # not long enough
    assert check_stuck(lim, 1.0, 0.2, 0.001).action == Action.OK  # X_r barely moved
    # a reading at zero is what no contact reads: a stuck zero cannot be told from it
    assert check_stuck(lim, 0.0, 10.0, 0.02).action == Action.OK


def _stuck_run(sup: Supervisor, readings, dx_per_tick: float) -> None:
    """Feed readings (N), the controller's offset moving dx_per_tick (m) a tick."""
    x_d, out, offset = np.zeros(3), np.zeros(3), 0.0
    for k, f in enumerate(readings):
        t = k * 0.001
        ok = sup.sense(0, t, f, 0.0)
        offset += dx_per_tick
        sup.command(0, t, offset if ok else None, False, x_d, out)
        if sup.stopped:
            return


def test_a_reading_stuck_after_it_changed_while_the_offset_moves_safe_stops() -> None:
    lim = SafetyConfig(max_step_m=1.0)
    sup = Supervisor([_robot("r", lim, np.zeros(3))])
    readings = [0.5 + 0.001 * k for k in range(100)] + [0.6] * 1000
    _stuck_run(sup, readings, 2e-5)  # 20 mm/s: 2 mm in 0.1 s
    assert sup.stopped
    assert sup.events[-1].values["code"] == "sensor.stuck"
    assert sup.stopped_at == pytest.approx(0.099 + 0.1, abs=0.002)
    assert "check the sensor" in sup.stop_reason


def test_a_reading_stuck_from_the_start_or_steady_with_a_still_offset_does_not_trip() -> None:
    lim = SafetyConfig(max_step_m=1.0)
    sup = Supervisor([_robot("r", lim, np.zeros(3))])
    _stuck_run(sup, [0.6] * 2000, 2e-5)  # never changed: cannot be told from a steady reading
    assert not sup.stopped
    sup = Supervisor([_robot("r", lim, np.zeros(3))])
    # a quantised steady state: one ADC level for long stretches, the offset creeping
    readings = [1.0 + 0.0098 * ((k // 300) % 2) for k in range(3000)]
    _stuck_run(sup, readings, 1e-7)
    assert not sup.stopped
