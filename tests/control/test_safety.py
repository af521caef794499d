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
    bad = [f for f, _ in seq if not (math.isfinite(f) and f <= LIM.max_force_n and f < 0.95 * 10.0)]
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
