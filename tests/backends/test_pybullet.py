"""The pybullet backend: the contact behaves like eq. 4's spring with the configured stiffness."""

from __future__ import annotations

import numpy as np
import pytest

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT

ONE_FINGER = """
name: press
duration_s: 6.0
backend: {{type: pybullet, support: false, object_fixed: true}}
object:
  stiffness_n_per_m: {k}
  damping_n_s_per_m: 0.5
  position_m: [0.0, 0.25, 0.10]
robots:
  serial:
    spec: {root}/robots/planar_3r/robot.yaml
    base: {{position_m: [0.30311, 0.27152, 0.10], rpy_rad: [0, 0, 3.141592653589793]}}
    approach_axis: [-1, 0, 0]
    controller: {{type: optimal_admittance, force_ref_n: {f}, gamma: 0.002, alpha: 0.0}}
    motion: {{type: joint_pid, kp: [100.0, 60.0, 4.0], kd: [1.2, 0.4, 0.03], ki: [100.0, 60.0, 4.0]}}
    trajectory: {{type: waypoints, points: [{{t_s: 0, at: start}}, {{t_s: 2, position_m: [0.0245, 0.25, 0.10]}}]}}
recording: {{enabled: false}}
"""


@pytest.mark.parametrize("k", [400.0, 800.0, 2000.0])
def test_contact_force_is_stiffness_times_depth(registries, write, k: float) -> None:
    """Hold a fingertip at a known depth (measured from the geometry) and compare the force."""
    ratios = []
    for f_ref in (0.5, 1.0, 2.0):
        path = write(f"press_{k}_{f_ref}.yaml", ONE_FINGER.format(k=k, f=f_ref, root=ROOT))
        loaded = load_experiment(path, registries)
        runtime = build(loaded, registries)
        result = run(runtime)
        assert result.status == "completed"
        h = runtime.history
        last = slice(h.count - 500, h.count)
        face_x = h.object[last, 0] + 0.025  # the block face the finger presses (W / 2 = 25 mm)
        depth = face_x - h.x[last, 0, 0]  # the fingertip's leading point is inside the face
        force = h.force_true[last, 0]
        assert np.all(depth > 0)
        ratios.append(float(np.mean(force) / np.mean(depth)))
    assert np.array(ratios) == pytest.approx(k, rel=0.05), ratios


def test_pybullet_needs_a_whole_number_of_steps_per_tick(registries, write) -> None:
    from coopgrasp.config.errors import ConfigError

    path = write(
        "bad_step.yaml",
        ONE_FINGER.format(k=800, f=1.0, root=ROOT).replace("support: false", "time_step_s: 0.0007"),
    )
    with pytest.raises(ConfigError, match="whole number of physics steps"):
        build(load_experiment(path, registries), registries)


def test_torques_are_held_for_the_whole_control_period(registries, write) -> None:
    """A torque commanded once acts on every physics step of the tick, as a motor drive holds
    it (pybullet's TORQUE_CONTROL lasts one stepSimulation): one 2 ms tick of two 1 ms steps
    is two 1 ms ticks with the same command, to the last bit; and twice one tick's motion."""

    def backend(rate_hz: int):
        text = ONE_FINGER.format(k=800, f=1.0, root=ROOT).replace(
            "duration_s: 6.0", f"duration_s: 1.0\nrate_hz: {rate_hz}"
        )
        runtime = build(load_experiment(write(f"hold{rate_hz}.yaml", text), registries), registries)
        assert runtime.backend.steps_per_tick == 1000 // rate_hz
        return runtime.backend

    tau = np.array([0.0, 0.0, 1e-3])  # N*m on the last joint, from rest
    slow, fast = backend(500), backend(1000)
    slow.command(0, tau)
    slow.step()
    fast.command(0, tau)
    fast.step()
    once = fast.read(0).dq_rad_s.copy()
    fast.command(0, tau)
    fast.step()
    assert slow.read(0).dq_rad_s.tolist() == fast.read(0).dq_rad_s.tolist()
    assert slow.read(0).q_rad.tolist() == fast.read(0).q_rad.tolist()
    assert slow.read(0).dq_rad_s[2] == pytest.approx(2 * once[2], rel=0.05)
    slow.close()
    fast.close()


@pytest.mark.slow
def test_same_experiment_and_seed_give_the_same_run_bit_for_bit(registries) -> None:
    """Reproducibility: two runs of stable_grasp (physics, sensor noise, IK, events) in one
    process, each with its own pybullet client, log identical joints, forces and positions; a
    different seed changes only the sensor noise's draw."""

    def history(seed: int):
        loaded = load_experiment(
            ROOT / "experiments" / "stable_grasp.yaml",
            registries,
            ["duration_s=3.0", f"seed={seed}", "recording.enabled=false"],
        )
        runtime = build(loaded, registries)
        result = run(runtime)
        assert result.status == "completed"
        h = runtime.history
        n = result.ticks
        return {
            "force": h.force[:n].copy(),
            "force_true": h.force_true[:n].copy(),
            "x": h.x[:n].copy(),
            "q": np.concatenate([h.q[i][:n] for i in range(2)], axis=1),
            "tau": np.concatenate([h.tau[i][:n] for i in range(2)], axis=1),
        }

    a, b, other = history(7), history(7), history(8)
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    assert a["force_true"].max() > 0.5  # in contact: the comparison covers the grasp
    assert not np.array_equal(a["force"], other["force"])  # another noise draw
