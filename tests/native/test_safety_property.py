"""Differential property: the Python reference and the compiled path (tick by tick, and in
spans) take the same safety decisions under NATURAL faults drawn by hypothesis — quantised and
saturating FlexiForce sensors, readings stuck by resolution, tight limits (force, offset,
step, joint margin and velocity), large gains that clamp or diverge, targets out of reach —
with no SensorFaults injection (which always hands the tick to Python). Required: the same
status, events (code, tick, values), supervisor counts and History columns on every path."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from coopgrasp import native
from coopgrasp.config.errors import ConfigError
from tests.native.paths import assert_same_runs, run_paths

pytestmark = [
    pytest.mark.skipif(not native.available(), reason=native.unavailable_reason()),
    pytest.mark.slow,
]


def _run_paths(*args):
    """run_paths, with a draw whose sensor cannot read its force limit rejected (the build
    refuses it on every path alike, before any tick: pipeline/build.py's full-scale check)."""
    try:
        return run_paths(*args)
    except ConfigError as exc:
        assume("calibrated full scale" not in str(exc))
        raise


@st.composite
def natural_faults(draw, physics: bool) -> list[str]:
    """Overrides of a shipped experiment that make the supervisor's checks fire by themselves."""
    robot = draw(st.sampled_from(["parallel", "serial"]))
    out = []
    limits = [0.95, 1.05, 10.0]  # safety.max_force_n: one the sensor's full scale can read
    if draw(st.booleans()):  # a coarse or saturating sensor
        bits = draw(st.integers(2, 10))
        full = draw(st.sampled_from([1.2, 2.0, 5.0, 10.0]))
        rng = draw(st.sampled_from([1.0, 1.5, 100.0]))
        cap = min(rng, 15.0 if physics else full)  # stable_grasp's calibrated full scale: 15 N
        limits = [v for v in limits if v <= 0.9 * cap] or [round(0.9 * cap, 3)]
        out.append(f"safety.max_force_n={draw(st.sampled_from(limits))}")
        if physics:  # stable_grasp's own sensor block: only its numbers change
            out += [
                f"robots.{robot}.sensor.adc_bits={bits}",
                f"robots.{robot}.sensor.range_n={rng}",
            ]
        else:
            out.append(
                f"robots.{robot}.sensor={{type: flexiforce_a201, adc_bits: {bits}, "
                f"full_scale_n: {full}, range_n: {rng}}}"
            )
    if draw(st.booleans()):
        out.append(f"safety.max_force_n={draw(st.sampled_from(limits))}")
    if draw(st.booleans()):
        out.append(f"safety.max_offset_m={draw(st.sampled_from([0.001, 0.003, 0.02]))}")
    if draw(st.booleans()):
        out.append(f"safety.max_step_m={draw(st.sampled_from([0.00001, 0.00003, 0.002]))}")
    if draw(st.booleans()):
        out.append(f"safety.stuck_time_s={draw(st.sampled_from([0.02, 0.05, 0.1]))}")
        out.append(f"safety.stuck_offset_m={draw(st.sampled_from([0.0002, 0.001, 0.002]))}")
    if draw(st.booleans()):  # a gain that clamps, chatters or diverges
        gamma = draw(st.sampled_from([0.0005, 0.003, 0.02, 0.3]))
        out.append(f"robots.{robot}.controller.gamma={gamma}")
    if physics and draw(st.booleans()):
        out.append(f"safety.joint_margin_rad={draw(st.sampled_from([0.0, 0.01, 0.3]))}")
        frac = draw(st.sampled_from([0.02, 0.1, 1.0]))
        out.append(f"safety.max_joint_velocity_fraction={frac}")
    if physics and draw(st.booleans()):  # a target out of reach
        y = draw(st.sampled_from([0.25, 0.5, 0.9]))
        out.append(f"robots.{robot}.trajectory.points.1.position_m=[0.0, {y}, 0.1]")
    return out


@settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(faults=natural_faults(physics=False), duration=st.sampled_from([2.0, 4.0]))
def test_natural_faults_decide_the_same_on_every_path_ideal(registries, faults, duration) -> None:
    runs = _run_paths(registries, "ideal_grasp", [f"duration_s={duration}", *faults])
    assert_same_runs(runs)


@settings(
    max_examples=6,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(faults=natural_faults(physics=True))
def test_natural_faults_decide_the_same_on_every_path_mujoco(registries, faults) -> None:
    runs = _run_paths(registries, "stable_grasp", ["duration_s=1.5", *faults], "mujoco")
    # the events always; the Python History where the arm stays away from its singularity
    # (a target out of reach amplifies the IK's 1e-9 rounding: test_safety_table.CHAOTIC)
    assert_same_runs(runs, not any("points.1" in f for f in faults))


@settings(
    max_examples=3,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(faults=natural_faults(physics=True))
def test_natural_faults_decide_the_same_on_both_paths_pybullet(registries, faults) -> None:
    runs = _run_paths(
        registries, "stable_grasp", ["duration_s=1.5", *faults], "pybullet", ("python", "native")
    )
    assert_same_runs(runs, not any("points.1" in f for f in faults))
