"""Trajectories against their closed forms: waypoints (min-jerk and linear), sinusoid, sum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopgrasp.config.components import SinusoidConfig, WaypointsConfig
from coopgrasp.config.schema import SumTrajectoryConfig
from coopgrasp.control.trajectory import Sinusoid, SumTrajectory, Waypoints, min_jerk
from coopgrasp.core.setup import ComponentContext


def _way(points, interpolation="min_jerk") -> Waypoints:
    return Waypoints(WaypointsConfig(type="waypoints", points=points, interpolation=interpolation))


def test_min_jerk_has_zero_velocity_and_acceleration_at_both_ends() -> None:
    h = 1e-6
    assert min_jerk(0.0) == 0.0 and min_jerk(1.0) == 1.0 and min_jerk(0.5) == 0.5
    for s in (0.0, 1.0):
        lo, hi = max(0.0, s - h), min(1.0, s + h)
        assert abs((min_jerk(hi) - min_jerk(lo)) / (hi - lo)) < 1e-5
    # the peak velocity of a min-jerk blend is 15/8 of the mean
    assert (min_jerk(0.5 + h) - min_jerk(0.5 - h)) / (2 * h) == pytest.approx(15 / 8)


@settings(max_examples=100, deadline=None)
@given(t=st.floats(-1.0, 5.0), x1=st.floats(-1, 1), x2=st.floats(-1, 1))
def test_waypoints_hold_outside_and_blend_inside(t, x1, x2) -> None:
    w = _way([{"t_s": 0, "position_m": [x1, 0, 0]}, {"t_s": 2, "position_m": [x2, 1, 0]}])
    out = w.position(t, np.zeros(3))
    if t <= 0:
        assert out.tolist() == [x1, 0, 0]
    elif t >= 2:
        assert out.tolist() == [x2, 1, 0]
    else:
        b = min_jerk(t / 2)
        np.testing.assert_allclose(out, [x1 + (x2 - x1) * b, b, 0], atol=1e-12)
    lin = _way(
        [{"t_s": 0, "position_m": [x1, 0, 0]}, {"t_s": 2, "position_m": [x2, 1, 0]}], "linear"
    )
    s = min(max(t / 2, 0.0), 1.0)
    np.testing.assert_allclose(lin.position(t, np.zeros(3)), [x1 + (x2 - x1) * s, s, 0], atol=1e-12)


def test_a_start_waypoint_follows_where_the_robot_really_is() -> None:
    w = _way([{"t_s": 0, "at": "start"}, {"t_s": 1, "position_m": [0.1, 0, 0]}])
    assert w.needs_start and w.initial_position() is None
    w.bind_start(np.array([0.3, 0.2, 0.1]))
    assert w.position(0.0, np.zeros(3)).tolist() == [0.3, 0.2, 0.1]


def test_sinusoid_and_sum() -> None:
    cfg = SinusoidConfig(
        type="sinusoid", amplitude_m=0.02, frequency_hz=0.25, start_s=1.0, ramp_s=0.0
    )
    sin = Sinusoid(cfg)
    for t in (0.0, 1.0, 2.0, 3.5):
        expect = 0.0 if t < 1.0 else 0.02 * math.sin(2 * math.pi * 0.25 * (t - 1.0))
        assert sin.position(t, np.zeros(3))[0] == pytest.approx(expect, abs=1e-15)

    from coopgrasp.builtins import default_registries

    registries = default_registries(plugins=False)
    ctx = ComponentContext(
        "r", ("trajectory",), 0.001, np.random.default_rng(0), registries=registries
    )
    way = WaypointsConfig(type="waypoints", points=[{"t_s": 0, "position_m": [0.1, 0.2, 0.3]}])
    total = SumTrajectory(SumTrajectoryConfig(type="sum", terms=[way, cfg]), ctx)
    np.testing.assert_allclose(total.position(2.0, np.zeros(3)), [0.1 + 0.02, 0.2, 0.3], atol=1e-15)


def test_sum_is_a_registered_trajectory_type(registries) -> None:
    assert "sum" in registries.trajectory.tags()
