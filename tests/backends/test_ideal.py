"""The ideal backend against eq. 4 and Newton: spring forces, the object's motion, events."""

from __future__ import annotations

import numpy as np
import pytest

from coopgrasp.backends.ideal import contact_force_n
from coopgrasp.config.load import load_experiment
from coopgrasp.core.protocols import (
    ChangesObjectFriction,
    DisplacesObject,
    PushesObject,
    ReportsObjectPose,
    ReportsTrueContacts,
    Simulated,
)
from coopgrasp.pipeline.build import build

EXP = """
name: ideal_unit
duration_s: 1
backend: {{type: ideal, object_fixed: {fixed}}}
object: {{position_m: [0, 0, 0], stiffness_n_per_m: 800, mass_kg: 0.1}}
robots:
  left:
    approach_axis: [1, 0, 0]
    controller: {{type: optimal_admittance, gamma: 0.001}}
    trajectory: {{type: waypoints, points: [{{t_s: 0, position_m: [-0.024, 0, 0]}}]}}
  right:
    approach_axis: [-1, 0, 0]
    controller: {{type: optimal_admittance, gamma: 0.001}}
    trajectory: {{type: waypoints, points: [{{t_s: 0, position_m: [0.025, 0, 0]}}]}}
"""


def _backend(write, registries, fixed: bool):
    rt = build(load_experiment(write("i.yaml", EXP.format(fixed=fixed)), registries), registries)
    return rt.backend


def test_eq4_never_pulls() -> None:
    assert contact_force_n(-0.001, 0.0, 800, 0) == 0.0
    assert contact_force_n(0.001, 0.0, 800, 0) == pytest.approx(0.8)
    assert contact_force_n(0.001, -10.0, 800, 1.0) == 0.0  # damping cannot make it pull


def test_capabilities(write, registries) -> None:
    b = _backend(write, registries, True)
    for cap in (Simulated, PushesObject, DisplacesObject, ReportsObjectPose, ReportsTrueContacts):
        assert isinstance(b, cap), cap
    assert not isinstance(b, ChangesObjectFriction)  # no friction in the paper's model


def test_a_free_object_is_pushed_by_the_net_contact_force(write, registries) -> None:
    b = _backend(write, registries, False)
    # left is 1 mm into the 50 mm block, right just touches: net 0.8 N along +x on 0.1 kg
    b.step()
    assert b.read(0).force_true_n == pytest.approx(0.8)
    assert b.read(1).force_true_n == 0.0
    dt = 0.001
    pos, quat = b.object_pose()
    assert pos[0] == pytest.approx(0.8 / 0.1 * dt * dt)  # semi-implicit Euler, one step
    assert quat.tolist() == [0.0, 0.0, 0.0, 1.0]
    assert b.true_contact(0).normal_n == pytest.approx(0.8)
    assert b.true_contact(0).tangential_n == 0.0
    assert b.simulated_time_s() == pytest.approx(dt)


def test_a_push_moves_only_along_the_grasp_axis_and_a_displacement_frees_it(
    write, registries
) -> None:
    b = _backend(write, registries, False)
    b.command(0, np.array([-0.03, 0, 0]))  # both fingers off the block
    b.command(1, np.array([0.03, 0, 0]))
    b.add_object_force(np.array([0.1, 5.0, 0.0]))  # the y part has no direction to act in
    for _ in range(10):
        b.step()
    pos = b.object_position()
    assert pos[0] > 0 and pos[1] == 0.0 and pos[2] == 0.0
    b.displace_object(np.array([0.0, 0.2, 0.0]))  # across the grasp, far: it leaves
    b.step()
    assert b.read(0).force_true_n == 0.0 and b.object_position()[1] == pytest.approx(0.2)
