"""The admittance law against its closed form (DESIGN.md section 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopgrasp.config.load import load_experiment
from coopgrasp.control.admittance import (
    AdmittanceParams,
    AdmittanceState,
    admittance_step,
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
