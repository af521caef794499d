"""The native channel equals the Python reference classes step by step (to 1e-9), over long
random input sequences: the FlexiForce and ideal sensors (same seeded noise stream), the
optimal admittance law, waypoint / sinusoid / sum trajectories, and the tracking DLS IK with
closures; then whole ticks, including the ones handed back to Python."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopgrasp import native
from coopgrasp.config import components as c
from coopgrasp.config.load import load_experiment, load_robot_spec
from coopgrasp.config.schema import SafetyConfig
from coopgrasp.core.setup import ComponentContext
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.robots.kinematics import Kinematics
from coopgrasp.robots.model import load_robot_model
from tests.conftest import ROOT

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())
DT = 0.001
STEPS = 20_000


def _ctx(seed: int = 3, kin=None, approach=(1.0, 0.0, 0.0), safety=None) -> ComponentContext:
    return ComponentContext(
        "r",
        ("robots", "r"),
        DT,
        np.random.default_rng(seed),
        np.asarray(approach, float),
        kin,
        safety or SafetyConfig(),
    )


def _channel(sensor=None, controller=None, motion=None, trajectory=None, kin=None):
    from coopgrasp.control.admittance import OptimalAdmittance
    from coopgrasp.control.motion import EePositionMotion
    from coopgrasp.control.trajectory import Waypoints
    from coopgrasp.native.channel import NativeChannel
    from coopgrasp.sensors.ideal import IdealSensor

    ctx = _ctx(kin=kin)
    sensor = sensor or IdealSensor(c.IdealSensorConfig())
    controller = controller or OptimalAdmittance(
        c.OptimalAdmittanceConfig(type="optimal_admittance", gamma=0.001), ctx
    )
    motion = motion or EePositionMotion(c.EePositionMotionConfig())
    trajectory = trajectory or Waypoints(
        c.WaypointsConfig(type="waypoints", points=[{"t_s": 0, "position_m": [0, 0, 0]}])
    )
    nat, why = NativeChannel.create("r", sensor, controller, motion, trajectory, DT)
    assert nat is not None, why
    return nat


def _forces(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    """A random walk with jumps, unloaded stretches, negative and over-range samples."""
    walk = np.cumsum(rng.normal(0, scale * 0.01, n))
    jumps = np.where(rng.random(n) < 0.002, rng.normal(0, scale, n), 0.0).cumsum()
    f = np.abs(walk + jumps)
    f[rng.random(n) < 0.05] = 0.0
    f[rng.random(n) < 0.01] *= -1
    f[rng.random(n) < 0.002] = scale * 5
    return f


@pytest.mark.parametrize(
    "config",
    [
        {},  # data-sheet defaults
        {"full_scale_n": 10.0, "cutoff_hz": 30.0, "adc_bits": 10, "noise_n": 0.01},
        {"range_n": 20.0, "hysteresis_fs": 0.2, "drift_per_decade": 0.2, "adc_bits": 16},
        {"latency_s": 0.005, "linearity_error_fs": 0.1, "noise_n": 0.05},
        # the lab's calibration (issue 18): the native path maps the reading through the fit
        {
            "full_scale_n": 10.0,
            "calibration": {
                "procedure": {"loads_n": [0.5, 1.0, 2.0, 4.0], "hold_s": 2.0, "degree": 3}
            },
        },
    ],
)
def test_flexiforce_matches_python_with_the_same_noise(config) -> None:
    from coopgrasp.sensors.flexiforce import FlexiforceA201

    cfg = c.FlexiforceA201Config(type="flexiforce_a201", **config)
    py = FlexiforceA201(cfg, _ctx(seed=11))
    twin = FlexiforceA201(cfg, _ctx(seed=11))  # the component the native channel runs
    nat = _channel(sensor=twin)
    core = native.core()
    rng = np.random.default_rng(5)
    noise_rng = np.random.default_rng()
    noise_rng.bit_generator.state = twin.rng.bit_generator.state  # the stream Python draws
    noise: list[float] = []
    line = [0.0] * py.delay
    worst = 0.0
    for f in _forces(rng, STEPS, cfg.range_n * 0.2):
        f = float(f)
        ref = py.read(0.0, f)
        if not noise:  # the model's draw: blocks of 1024
            noise = noise_rng.standard_normal(1024).tolist()[::-1]
        got = core.flexiforce(nat.s.buf, f, noise.pop())
        line.append(got)  # the latency line lives in the tick; here it is the test's
        got = line.pop(0)
        worst = max(worst, abs(got - ref))
        assert nat.s.get("counts") == py.counts
    assert worst <= 1e-9


def test_admittance_matches_python_and_hands_clamps_back() -> None:
    from coopgrasp.control.admittance import OptimalAdmittance

    cfg = c.OptimalAdmittanceConfig(type="optimal_admittance", gamma=0.002, alpha=0.1)
    safety = SafetyConfig(max_offset_m=0.0015)
    py = OptimalAdmittance(cfg, _ctx(safety=safety))
    nat = _channel(controller=OptimalAdmittance(cfg, _ctx(safety=safety)))
    core = native.core()
    rng = np.random.default_rng(7)
    clamped = 0
    for f in _forces(rng, STEPS, 2.0):
        ref = py.step(float(f), DT)
        got = core.admittance(nat.s.buf, float(f))
        if got is None:  # clamped: Python's supervisor decides; the state comes back from it
            assert py.clamped
            clamped += 1
            nat.controller.state, nat.controller.last_error_n = py.state, py.last_error_n
            nat.from_python()
            continue
        assert not py.clamped
        assert abs(got - ref) <= 1e-9
        assert nat.s.get("last_error") == py.last_error_n
    assert clamped > 100  # the sequence does reach the limit


def _traj(config):
    from coopgrasp.control.trajectory import Sinusoid, SumTrajectory, Waypoints

    def one(cfg):
        return Waypoints(cfg) if cfg.type == "waypoints" else Sinusoid(cfg)

    if isinstance(config, list):  # built by the registry, as an experiment's `type: sum`
        from coopgrasp.builtins import default_registries
        from coopgrasp.config.schema import SumTrajectoryConfig

        ctx = ComponentContext(
            "r", ("robots", "r", "trajectory"), DT, np.random.default_rng(0),
            registries=default_registries(plugins=False),
        )  # fmt: skip
        return SumTrajectory(SumTrajectoryConfig(type="sum", terms=config), ctx)
    return one(config)


WP = c.WaypointsConfig(
    type="waypoints",
    points=[
        {"t_s": 0.0, "at": "start"},
        {"t_s": 1.5, "position_m": [0.01, -0.02, 0.3]},
        {"t_s": 2.0, "position_m": [0.02, 0.0, 0.31]},
        {"t_s": 7.25, "position_m": [-0.05, 0.1, 0.2]},
    ],
)
SIN = c.SinusoidConfig(
    type="sinusoid",
    axis=[0.6, 0.8, 0.0],
    amplitude_m=0.015,
    frequency_hz=0.37,
    phase_rad=0.4,
    start_s=1.0,
    ramp_s=2.5,
    center_m=[0.001, 0.002, 0.003],
)


@pytest.mark.parametrize(
    "config",
    [WP, WP.model_copy(update={"interpolation": "linear"}), SIN, [WP, SIN], [SIN, WP, SIN]],
    ids=["min_jerk", "linear", "sinusoid", "sum", "sum3"],
)
def test_trajectories_match_python(config) -> None:
    traj = _traj(config)
    start = np.array([0.1, 0.2, 0.3])
    for term in getattr(traj, "terms", [traj]):
        term.bind_start(start)
    nat = _channel(trajectory=traj)
    core = native.core()
    got, ref = np.zeros(3), np.zeros(3)
    times = np.concatenate([np.random.default_rng(2).uniform(-0.5, 10, STEPS), [0, 1.5, 2, 7.25]])
    for t in times:
        traj.position(float(t), ref)
        core.trajectory(nat.s.buf, float(t), got)
        assert np.abs(got - ref).max() <= 1e-12, t


@pytest.mark.parametrize("robot", ["planar_3r", "five_bar"])
def test_tracking_ik_matches_python(robot: str) -> None:
    """A target walking about the workspace (and sometimes out of reach), warm-started like the
    motion controller: the same q, convergence, residual and iterations at every solve."""
    from coopgrasp.control.pid import JointPidMotion

    spec = load_robot_spec(ROOT / "robots" / robot / "robot.yaml").model
    base = {"base_position_m": (0.1, -0.2, 0.05), "base_rpy_rad": (0.0, 0.0, 0.7)}
    py_kin = Kinematics(load_robot_model(spec), **base)
    nat_kin = Kinematics(load_robot_model(spec), **base)
    n = py_kin.n_actuated
    pid = c.JointPidConfig(type="joint_pid", kp=[1.0] * n, kd=[0.0] * n, ki=[0.0] * n)
    approach = (1.0, 0.0, 0.0)
    motion = JointPidMotion(pid, _ctx(kin=nat_kin, approach=approach))
    nat = _channel(motion=motion, kin=nat_kin)
    R = py_kin.orientation_for(np.array(approach)) if py_kin.rot_rows else None
    core = native.core()
    rng = np.random.default_rng(13)
    home = py_kin.fk(py_kin.home_q[py_kin.act])
    seed_py = py_kin.home_q[py_kin.act].copy()
    seed_nat = seed_py.copy()
    out = np.zeros(n)
    target = home.copy()
    failures = 0
    for i in range(4000):
        step = rng.normal(0, 2e-4, 3) if rng.random() > 0.01 else rng.normal(0, 0.03, 3)
        step[2] = 0.0  # both robots are planar in their base's xy plane
        target = target + step if i % 500 else home.copy()
        res = py_kin.ik(target, R, seed_py)
        ok = core.ik(nat.s.buf, target, seed_nat, out)
        assert ok == res.ok
        if ok:
            assert np.abs(out - res.q).max() <= 1e-9, i
            assert abs(nat.s.get("ik_residual") - res.residual) <= 1e-9
            assert nat.s.get("ik_iterations") == res.iterations
            seed_py, seed_nat = res.q, out.copy()
        else:  # 50 DLS steps at an unreachable target: where they end is rounding (the loop
            # hands such a tick to Python, whose supervisor holds the last q_d)
            failures += 1
    assert failures > 0  # the walk does leave the workspace now and then


# --- whole ticks, through the loop ------------------------------------------------------------


def _pair(registries, name: str, overrides: list[str]):
    out = []
    for use_native in (False, True):
        loaded = load_experiment(ROOT / "experiments" / f"{name}.yaml", registries, overrides)
        runtime = build(loaded, registries, native=use_native)
        result = run(runtime)
        out.append((runtime, result))
    return out


def _same_run(py, nat) -> None:
    (rp, res_p), (rn, res_n) = py, nat
    assert rp.control_path == "python" and rn.control_path == "native"
    assert res_p.status == res_n.status and res_p.ticks == res_n.ticks
    hp, hn, n = rp.history, rn.history, rp.history.count
    same = np.testing.assert_allclose  # NaN where the other has NaN (a NaN fault), else 1e-9
    for field in ("force", "force_true", "x_r", "x_d", "x_c", "x", "error", "object"):
        same(getattr(hn, field)[:n], getattr(hp, field)[:n], rtol=0, atol=1e-9, err_msg=field)
    for i in range(len(rp.channels)):
        for field in ("q_d", "tau", "q"):
            a, b = getattr(hp, field)[i][:n], getattr(hn, field)[i][:n]
            same(b, a, rtol=0, atol=1e-9, err_msg=f"{field}[{i}]")
    assert [(e.t_s, e.name, e.values) for e in res_p.events] == [
        (e.t_s, e.name, e.values) for e in res_n.events
    ]
    assert rp.supervisor.counts == rn.supervisor.counts


FAULTS = [
    "events=["
    "{type: sensor_fault, robot: parallel, fault: spike, magnitude_n: 0.3, t_s: 0.5, duration_s: 0.05},"
    "{type: sensor_fault, robot: serial, fault: dropout, t_s: 0.8, duration_s: 0.02},"
    "{type: sensor_fault, robot: parallel, fault: stuck, t_s: 1.0, duration_s: 0.1},"
    "{type: target_offset, robot: serial, offset_m: [0.0, 0.004, 0.0], t_s: 1.2, duration_s: 0.2},"
    "{type: push_object, t_s: 1.5, force_n: [-0.6, 0, 0], duration_s: 0.3},"
    "{type: sensor_fault, robot: serial, fault: nan, t_s: 2.5}"
    "]",
]


def test_faults_hand_ticks_back_and_the_runs_agree(registries) -> None:
    """Faults, clamps and a latched stop on the ideal backend: every tick that is not normal
    runs in Python, and the whole run equals the Python path's."""
    py, nat = _pair(registries, "ideal_grasp", ["duration_s=4", "safety.max_step_m=0.001", *FAULTS])
    _same_run(py, nat)
    assert nat[1].status == "safe_stop"
    ch = nat[0].channels
    assert all(c.native.native_ticks > 1500 for c in ch)
    handed = {k for c in ch for k in c.native.handed_back}
    assert {"fault", "stopped", "command"} <= handed, handed


def test_a_ring_history_hands_ticks_back_as_a_whole_one(registries) -> None:
    """The faults run again with a ring History of 0.3 s on the native path (the ring comes
    round between hand-backs): the same events, counts and rows as the Python path's whole
    History."""
    over = ["duration_s=4", "safety.max_step_m=0.001", *FAULTS]
    ring_over = [*over, "recording.history_s=0.3", "recording.flush_period_s=0.05"]
    loaded = load_experiment(ROOT / "experiments" / "ideal_grasp.yaml", registries, over)
    rp = build(loaded, registries, native=False)
    res_p = run(rp)
    loaded = load_experiment(ROOT / "experiments" / "ideal_grasp.yaml", registries, ring_over)
    rn = build(loaded, registries, native=True, ring=True)
    res_n = run(rn)
    hn, hp = rn.history, rp.history
    assert hn.ring and hn.rows == 300 and res_n.ticks == res_p.ticks
    assert all(c.native.native_ticks > 1500 for c in rn.channels)
    assert [(e.t_s, e.name, e.values) for e in res_p.events] == [
        (e.t_s, e.name, e.values) for e in res_n.events
    ]
    assert rp.supervisor.counts == rn.supervisor.counts
    a, b = hn.first, hn.count
    for field in ("force", "x_r", "x_c", "error"):
        np.testing.assert_allclose(
            hn.take(getattr(hn, field), a, b), getattr(hp, field)[a:b], rtol=0, atol=1e-9
        )


@pytest.mark.slow
def test_pybullet_faults_and_unreachable_targets_agree(registries) -> None:
    """The same in pybullet with the joint PID: a sensor spike, a target out of reach (the IK's
    HOLD), the joint-velocity stop that the jump back causes, and the latched stop after it."""
    overrides = [
        "duration_s=3",
        "safety.max_step_m=1.0",  # the target jumps out of reach at once
        "events=["
        "{type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}},"
        "{type: sensor_fault, robot: parallel, fault: spike, magnitude_n: 0.5, t_s: 1.0, duration_s: 0.05},"
        "{type: target_offset, robot: serial, offset_m: [0.0, 0.5, 0.0], t_s: 2.0, duration_s: 0.1}"
        "]",
    ]
    py, nat = _pair(registries, "stable_grasp", overrides)
    _same_run(py, nat)
    assert nat[1].status == "safe_stop"
    ch = nat[0].channels
    assert all(c.native.native_ticks > 1900 for c in ch)
    assert {"fault", "stopped"} <= set(ch[0].native.handed_back)
    assert {"ik", "joints", "stopped"} <= set(ch[1].native.handed_back)
    assert nat[0].supervisor.counts.get("HOLD:ik.unreachable", 0) > 50
    assert math.isfinite(nat[0].history.force[: nat[0].history.count].sum())
