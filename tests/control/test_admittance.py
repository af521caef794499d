"""The admittance law against its closed form (docs/design.md section 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopgrasp.config.load import load_experiment
from coopgrasp.control.admittance import (
    AdmittanceParams,
    AdmittanceState,
    admittance_step,
    delay_bound_margin,
    grasp_time_constants_s,
    time_constant_s,
)
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import PUSH_PULL


def test_step_is_the_integral_form_of_eq_10() -> None:
    p = AdmittanceParams(force_ref_n=1.0, gain_m_per_n_s=0.5, alpha_s=0.2)
    state = AdmittanceState()
    forces = [0.0, 0.3, 0.9, 1.4]
    dt = 0.01
    errors = [1.0 - f for f in forces]
    for k, f in enumerate(forces):
        offset, err, _, state = admittance_step(p, state, f, dt)
        expected = 0.5 * (sum(e * dt for e in errors[: k + 1]) + 0.2 * (errors[k] - errors[0]))
        assert err == pytest.approx(errors[k])
        assert offset == pytest.approx(expected, rel=1e-12)


def test_no_force_means_the_finger_advances_at_gain_times_reference() -> None:
    p = AdmittanceParams(1.0, 0.001, 0.1)
    state = AdmittanceState()
    for _ in range(1000):
        offset, _, _, state = admittance_step(p, state, 0.0, 0.001)
    assert offset == pytest.approx(0.001 * 1.0 * 1.0, rel=1e-9)  # G * F_r * t


@pytest.mark.parametrize(
    ("gamma", "alpha", "k_o"),
    [(0.001, 0.1, 800.0), (0.00022, 0.1, 800.0), (0.002, 0.0, 300.0), (0.0005, 0.5, 1500.0)],
)
def test_force_error_decays_with_the_closed_form_time_constant(
    registries, write, gamma: float, alpha: float, k_o: float
) -> None:
    f_r = 1.0
    depth0 = 3.0 / k_o  # start 3 N deep, so E(0) = -2 N
    tau = time_constant_s(gamma, alpha, k_o)
    duration = min(5.0 * tau, 30.0)
    path = write(
        "cf.yaml",
        PUSH_PULL.format(
            duration=duration, k_o=k_o, f_r=f_r, gamma=gamma, alpha=alpha, x0=-0.025 + depth0
        ),
    )
    loaded = load_experiment(path, registries)
    runtime = build(loaded, registries)
    result = run(runtime)
    assert result.status == "completed"
    h = runtime.history
    t = h.t_s
    e = h.error[: h.count, 0]
    e0 = f_r - k_o * depth0
    assert e[0] == pytest.approx(e0, rel=1e-9)
    closed = e0 * np.exp(-t / tau)
    worst = float(np.max(np.abs(e - closed)))
    assert worst < 0.01 * f_r, f"max |E - E0 exp(-t/tau)| = {worst:.4g} N (tau = {tau:.3f} s)"
    # and it really converged: the last error is a small fraction of the first
    assert abs(e[-1]) < abs(e0) * math.exp(-4.0)


def test_offset_limit_freezes_the_integral_no_windup() -> None:
    p = AdmittanceParams(1.0, 0.01, 0.1, offset_limit_m=0.002)
    state = AdmittanceState()
    for _ in range(5000):  # 5 s without contact: unbounded, X_r would reach 0.05 m
        offset, _, clamped, state = admittance_step(p, state, 0.0, 0.001)
    assert 0.002 - 1e-4 < offset <= 0.002 and clamped  # held at the last admissible integral
    # contact comes back with a big force: X_r leaves the limit at once, no stored windup
    offset, _, clamped, state = admittance_step(p, state, 3.0, 0.001)
    assert not clamped and offset < 0.002


@pytest.mark.parametrize(
    ("params", "force"),
    [
        (AdmittanceParams(1.0, math.inf, 0.1, 0.02), 0.5),  # gamma = inf
        (AdmittanceParams(1.0, math.inf, 0.1, 0.02), 1.0),  # inf * 0
        (AdmittanceParams(math.inf, 0.2, 0.1, 0.02), 0.5),  # force_ref_n = inf
        (AdmittanceParams(-math.inf, 0.2, 0.1, 0.02), 0.5),
        (AdmittanceParams(1.0, 0.2, math.inf, 0.02), 0.5),  # alpha = inf
        (AdmittanceParams(1.0, 0.2, 0.1, 0.02), math.nan),  # a NaN sample (never let through)
        (AdmittanceParams(math.nan, 0.2, 0.1, 0.02), 0.5),
    ],
)
def test_non_finite_anywhere_in_the_law_is_nan_never_a_clamped_push(params, force) -> None:
    state = AdmittanceState()
    for _ in range(3):
        offset, _, clamped, state = admittance_step(params, state, force, 0.001)
        assert math.isnan(offset) and not clamped


def test_a_non_finite_offset_is_an_offset_not_finite_safe_stop() -> None:
    from coopgrasp.config.schema import SafetyConfig
    from coopgrasp.control.safety import SupervisedRobot, Supervisor

    lim = SafetyConfig()
    x0 = np.zeros(3)
    sup = Supervisor([SupervisedRobot("r", lim, np.array([1.0, 0, 0]), 10.0, x0, x0.copy())])
    params = AdmittanceParams(1.0, math.inf, 0.1, lim.max_offset_m)
    offset, *_ = admittance_step(params, AdmittanceState(), 0.5, 0.001)
    out = np.zeros(3)
    sup.command(0, 0.0, offset, False, np.zeros(3), out)
    assert sup.stopped and sup.events[-1].values["code"] == "offset.not_finite"
    assert np.all(np.isfinite(out)) and abs(sup.offset_m(0)) <= lim.max_offset_m


FREE = """
name: free_block
duration_s: {duration}
backend: {{type: ideal}}
object:
  shape: {{type: box, size_m: [0.05, 0.05, 0.05]}}
  position_m: [0.0, 0.0, 0.0]
  stiffness_n_per_m: {k_o}
  damping_n_s_per_m: 0.0
robots:
{robots}
recording: {{enabled: false}}
"""
FINGER = """  f{i}:
    approach_axis: [{ax}, {ay}, 0]
    controller: {{type: optimal_admittance, force_ref_n: 1.0, gamma: {gamma}, alpha: {alpha}}}
    trajectory: {{type: waypoints, points: [{{t_s: 0, position_m: [{x}, {y}, 0]}}]}}
"""


def _free_block(write, registries, approaches, gammas, alpha, k_o, duration, depth_m):
    """Fingers starting `depth_m` deep in a free cube (W = 50 mm), X_d constant: the run."""
    robots = ""
    for i, ((ax, ay), gamma) in enumerate(zip(approaches, gammas, strict=True)):
        half = 0.025 * (abs(ax) + abs(ay))  # the cube's support along the approach (ideal model)
        x, y = -(half - depth_m) * ax, -(half - depth_m) * ay  # depth_m inside
        robots += FINGER.format(i=i, ax=ax, ay=ay, gamma=gamma, alpha=alpha, x=x, y=y)
    text = FREE.format(duration=duration, k_o=k_o, robots=robots.rstrip("\n"))
    runtime = build(load_experiment(write("free.yaml", text), registries), registries)
    result = run(runtime)
    assert result.status == "completed", result.error
    return runtime.history


def _fitted_tau(t: np.ndarray, e: np.ndarray) -> float:
    use = (np.abs(e) < 0.9 * np.abs(e[0])) & (np.abs(e) > 1e-3 * np.abs(e[0]))
    return -1.0 / np.polyfit(t[use], np.log(np.abs(e[use])), 1)[0]


@pytest.mark.parametrize(("g1", "g2"), [(0.00022, 0.001), (0.001, 0.001), (0.0001, 0.003)])
def test_two_fingers_on_a_free_block_share_the_mean_gains_time_constant(
    registries, write, g1: float, g2: float
) -> None:
    """docs/design.md section 1: both errors are equal at every instant and decay with the mean
    gain, tau = (1 + alpha G K_o) / (G K_o), G = (G1 + G2) / 2 (the paper's 4.5x different
    gains give one force curve)."""
    alpha, k_o = 0.1, 800.0
    mean = 0.5 * (g1 + g2)
    tau = time_constant_s(mean, alpha, k_o)
    (closed,) = grasp_time_constants_s([g1, g2], alpha, k_o, [(1, 0, 0), (-1, 0, 0)])
    assert closed == pytest.approx(tau, rel=1e-12)
    h = _free_block(
        write, registries, [(1, 0), (-1, 0)], [g1, g2], alpha, k_o, min(6 * tau, 40), 3.0 / k_o
    )
    t, e = h.t_s, h.error[: h.count]
    # one force curve (to 1 % of E(0): the discrete alpha feed-through differs for a few ticks)
    np.testing.assert_allclose(e[:, 0], e[:, 1], atol=0.01 * abs(e[0, 0]))
    assert _fitted_tau(t, e[:, 0]) == pytest.approx(tau, rel=0.01)
    e0 = e[0, 0]
    assert np.max(np.abs(e[:, 0] - e0 * np.exp(-t / tau))) < 0.01 * abs(e0)
    if g1 != g2:  # the one-finger form with either gain misses
        assert abs(_fitted_tau(t, e[:, 0]) / time_constant_s(g1, alpha, k_o) - 1) > 0.2


def test_three_fingers_at_120_degrees_follow_the_p_finger_closed_form(registries, write) -> None:
    """The force balance fixes how p gains combine: for three fingers at 120 degrees the
    balanced force set is (1, 1, 1), so the one mode has the mean gain of all three."""
    c, s = -0.5, math.sqrt(3) / 2
    approaches = [(1.0, 0.0), (c, s), (c, -s)]
    gammas = [0.0005, 0.001, 0.002]
    alpha, k_o = 0.1, 800.0
    (tau,) = grasp_time_constants_s(gammas, alpha, k_o, [(*a, 0.0) for a in approaches])
    assert tau == pytest.approx(time_constant_s(np.mean(gammas), alpha, k_o), rel=1e-12)
    h = _free_block(write, registries, approaches, gammas, alpha, k_o, 6 * tau, 3.0 / k_o)
    t, e = h.t_s, h.error[: h.count]
    np.testing.assert_allclose(e[:, 0], e[:, 1], atol=0.01 * abs(e[0, 0]))
    np.testing.assert_allclose(e[:, 0], e[:, 2], atol=0.01 * abs(e[0, 0]))
    assert _fitted_tau(t, e[:, 0]) == pytest.approx(tau, rel=0.01)


def test_the_three_finger_experiment_has_the_closed_forms_time_constant(registries) -> None:
    """experiments/three_fingers_ideal.yaml with three different gains: its errors decay with
    the p-finger closed form's time constant (fitted after the pinch, before the push)."""
    from tests.conftest import ROOT

    gammas = [0.0005, 0.001, 0.002]
    overrides = [f"robots.f{i + 1}.controller.gamma={g}" for i, g in enumerate(gammas)]
    overrides += ["object.damping_n_s_per_m=0", "duration_s=11.9"]
    loaded = load_experiment(
        ROOT / "experiments" / "three_fingers_ideal.yaml", registries, overrides
    )
    exp = loaded.model
    approaches = [r.approach_axis for r in exp.robots.values()]
    (tau,) = grasp_time_constants_s(gammas, 0.1, 800.0, approaches)
    runtime = build(loaded, registries)
    assert run(runtime).status == "completed"
    h = runtime.history
    t, e = h.t_s, h.error[: h.count]
    after = t >= 2.5  # X_d is constant from t = 2 s; every finger touches by then
    assert np.all(h.force[after] > 0.1)
    for i in range(3):
        assert _fitted_tau(t[after], e[after, i]) == pytest.approx(tau, rel=0.01)


@pytest.mark.parametrize("side", [0.97, 1.03])
def test_the_delay_bound_separates_convergence_from_oscillation(
    registries, write, side: float
) -> None:
    """alpha G K_o < 1 - G K_o dt / 2 with one tick of delay: just inside the bound the
    errors die out, just outside they grow (two fingers, free block, the mean gain)."""
    k_o, dt, alpha = 800.0, 0.001, 0.1
    g_edge = 1.0 / (k_o * (alpha + dt / 2))  # where alpha G K_o = 1 - G K_o dt/2
    g = side * g_edge
    assert (delay_bound_margin(g, alpha, k_o, dt) > 0) == (side < 1)
    h = _free_block(write, registries, [(1, 0), (-1, 0)], [g, g], alpha, k_o, 0.4, 0.2 / k_o)
    e = np.abs(h.error[: h.count, 0])
    early, late = e[10:60].max(), e[-50:].max()
    assert (late < early) == (side < 1), (early, late)
