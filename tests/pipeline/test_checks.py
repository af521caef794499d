"""`coopgrasp validate` warns, with the figure, when the one-tick-delay bound is broken (per
finger, with the contact's damping: control/bounds.py) or the declared F_r are not balanced."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopgrasp.control.bounds import (
    balanced_force_set,
    delay_bound_alpha_s,
    delay_polynomial,
    delay_spectral_radius,
)
from tests.conftest import ROOT

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")


def test_the_shipped_gains_are_inside_the_bound(cli) -> None:
    files = ("ideal_grasp", "one_finger", "stable_grasp", "transport", "three_finger")
    out = cli("validate", *(str(ROOT / "experiments" / f"{f}.yaml") for f in files))
    assert out.returncode == 0 and "warning" not in out.stderr, out.stderr


def test_the_serial_finger_of_ideal_grasp_is_bounded_by_its_own_gain_and_damping() -> None:
    # G = 1e-3, K_o = 800, c = 0.5, dt = 1 ms: the root crosses at z = -1, where the bound is
    # alpha = (2 - (k1 + k2) dt) / (2 (k1 + k2)), k1 + k2 = (K_o + 2 c/dt) G = 1.8
    assert delay_bound_alpha_s(1e-3, 800.0, 0.5, 1e-3) == pytest.approx(
        (2 - 1.8e-3) / 3.6, rel=1e-8
    )
    assert delay_bound_alpha_s(1e-3, 800.0, 0.5, 1e-3) == pytest.approx(0.555, abs=1e-3)


@settings(max_examples=60, deadline=None)
@given(
    g=st.floats(1e-5, 1e-2),
    k_o=st.floats(50.0, 5000.0),
    dt=st.sampled_from([1e-3, 2e-3, 5e-4]),
)
def test_without_damping_the_bound_is_the_closed_form(g: float, k_o: float, dt: float) -> None:
    # c = 0: alpha G K_o < 1 - G K_o dt / 2 (docs/design.md section 1)
    gk = g * k_o
    closed = (1 - gk * dt / 2) / gk if gk * dt < 2 else 0.0
    assert delay_bound_alpha_s(g, k_o, 0.0, dt) == pytest.approx(closed, rel=1e-6, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    g=st.floats(1e-5, 1e-2),
    k_o=st.floats(50.0, 5000.0),
    c=st.floats(0.0, 5.0),
)
def test_the_bound_separates_stable_roots_from_unstable_ones(
    g: float, k_o: float, c: float
) -> None:
    dt = 1e-3
    bound = delay_bound_alpha_s(g, k_o, c, dt)
    if bound == 0 or not math.isfinite(bound):
        return
    assert delay_spectral_radius(g, 0.98 * bound, k_o, c, dt) < 1
    assert delay_spectral_radius(g, 1.02 * bound, k_o, c, dt) > 1
    # at the bound a root is on the unit circle
    roots = np.roots(delay_polynomial(g, bound, k_o, c, dt))
    assert np.max(np.abs(roots)) == pytest.approx(1.0, abs=1e-6)


def test_a_broken_delay_bound_is_a_located_warning_with_its_figure(cli) -> None:
    # the serial finger alone: the mean gain (6.1e-4) would say alpha < 2.05 s is fine, its own
    # G = 1e-3 with c = 0.5 gives alpha < 0.5551 s
    out = cli("validate", IDEAL, "--set", "robots.serial.controller.alpha=0.6")
    assert out.returncode == 0, out.stderr  # a warning, not an error
    lines = [ln for ln in out.stderr.splitlines() if "warning" in ln]
    assert len(lines) == 1, out.stderr
    assert "warning: robots.serial.controller.alpha:" in lines[0]
    assert "alpha < 0.5551 s is stable (alpha = 0.6 s is 8 % past it)" in lines[0]
    assert "G = gamma K = 0.001 m/(N s) of serial" in lines[0]
    assert "c = 0.5 N s/m" in lines[0] and "lower gamma or alpha" in lines[0]


def test_validate_is_silent_inside_the_bound(cli) -> None:
    out = cli("validate", IDEAL, "--set", "robots.serial.controller.alpha=0.5")
    assert out.returncode == 0 and "warning" not in out.stderr, out.stderr


def test_the_bound_holds_over_the_declared_stiffness_range(cli) -> None:
    # inside the bound at K_o = 800, past it at the declared stiffest 1600 N/m
    out = cli(
        "validate",
        IDEAL,
        "--set",
        "robots.serial.controller.alpha=0.4",
        "--set",
        "uncertain.stiffness_n_per_m=[400, 1600]",
    )
    assert out.returncode == 0, out.stderr
    assert "K_o = 1600 N/m, the stiffest of [400, 1600] N/m" in out.stderr
    bound = delay_bound_alpha_s(1e-3, 1600.0, 0.5, 1e-3)
    assert f"alpha < {bound:.4g} s is stable" in out.stderr


def test_one_finger_against_a_fixed_object_uses_its_own_gain(cli) -> None:
    out = cli(
        "validate",
        str(ROOT / "experiments" / "one_finger.yaml"),
        "--set",
        "robots.finger.controller.gamma=0.013",
    )
    assert out.returncode == 0
    assert "G = gamma K = 0.013 m/(N s) of finger" in out.stderr


def test_each_sweep_point_that_breaks_the_bound_is_named(cli, write) -> None:
    sweep = write(
        "sweep.yaml",
        f"""
        name: gains
        base: {IDEAL}
        overrides: [duration_s=1]
        axes:
          - {{path: robots.serial.controller.gamma, values: [0.001, 0.03], label: gamma2}}
        """,
    )
    out = cli("validate", str(sweep))
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if "warning" in ln]
    assert len(lines) == 1 and lines[0].startswith("point 1 (gamma2=0.03):")


# --- the chatter onset found by simulation ------------------------------------------------


def _chatters(registries, alpha: float, gamma: float, damping: float) -> bool:
    """Whether the serial finger of ideal_grasp chatters at this alpha: its measured force's
    second difference over the run's last second (smooth: ~1e-7 N; chattering: newtons)."""
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build
    from coopgrasp.pipeline.runner import run

    loaded = load_experiment(
        IDEAL,
        registries,
        [
            f"robots.serial.controller.alpha={alpha!r}",
            f"robots.serial.controller.gamma={gamma!r}",
            f"object.damping_n_s_per_m={damping!r}",
            "duration_s=8",
            "events=[]",
            "expect={}",
        ],
    )
    runtime = build(loaded, registries)
    run(runtime)
    h = runtime.history
    t, f = h.t_s[: h.count], h.force[: h.count, list(h.robot_names).index("serial")]
    last = f[t > t[-1] - 1.0]
    return bool(np.max(np.abs(np.diff(last, 2))) > 0.01) or not np.isfinite(last).all()


@pytest.mark.slow
@pytest.mark.parametrize(("gamma", "damping"), [(0.001, 0.5), (0.001, 0.0), (0.003, 2.0)], ids=str)
def test_the_chatter_onset_in_simulation_is_the_bound(registries, gamma, damping) -> None:
    bound = delay_bound_alpha_s(gamma, 800.0, damping, 1e-3)
    lo, hi = 0.5 * bound, 2.0 * bound
    assert not _chatters(registries, lo, gamma, damping)
    assert _chatters(registries, hi, gamma, damping)
    while hi / lo > 1.02:
        mid = math.sqrt(lo * hi)
        if _chatters(registries, mid, gamma, damping):
            hi = mid
        else:
            lo = mid
    onset = math.sqrt(lo * hi)
    assert onset == pytest.approx(bound, rel=0.10), (onset, bound)


# --- balance ------------------------------------------------------------------------------


def _three_finger_directions(angles_deg) -> list[tuple[float, float, float]]:
    return [(math.cos(math.radians(a)), math.sin(math.radians(a)), 0.0) for a in angles_deg]


def test_the_nearest_balanced_set_of_the_outsiders_three_fingers() -> None:
    # 0/135/225 degrees with equal F_r settle at 1.207 / 0.854 N (measured by the outsider)
    balanced, net = balanced_force_set([1, 1, 1], _three_finger_directions([0, 135, 225]))
    assert balanced == pytest.approx([1.2071, 0.8536, 0.8536], abs=1e-4)
    assert net == pytest.approx(math.sqrt(2) - 1, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    angles=st.lists(st.floats(0, 360), min_size=2, max_size=5),
    refs=st.lists(st.floats(0.1, 5.0), min_size=5, max_size=5),
)
def test_the_nearest_balanced_set_is_balanced_and_nearest(angles, refs) -> None:
    a = _three_finger_directions(angles)
    f = np.array(refs[: len(a)])
    balanced, _ = balanced_force_set(f, a)
    assert np.linalg.norm(np.asarray(a).T @ balanced) < 1e-9 * max(1.0, np.abs(f).max())
    # nearest: the residual is orthogonal to every balanced set (a projection)
    again, _ = balanced_force_set(balanced, a)
    assert again == pytest.approx(balanced, abs=1e-9)
    assert float((f - balanced) @ balanced) == pytest.approx(0.0, abs=1e-9 * f @ f)


def test_an_unbalanced_three_finger_grasp_is_a_warning_naming_the_balanced_set(cli) -> None:
    exp = str(ROOT / "experiments" / "three_fingers_ideal.yaml")
    sets = []
    for name, deg in (("f1", 0), ("f2", 135), ("f3", 225)):
        x, y = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        sets += ["--set", f"robots.{name}.approach_axis=[{x!r}, {y!r}, 0]"]
    out = cli("validate", exp, *sets)
    assert out.returncode == 0, out.stderr
    assert "not in equilibrium" in out.stderr, out.stderr
    assert "sum F_r,i a_i = 0.4142 N" in out.stderr
    assert "1.207 N" in out.stderr and "0.8536 N" in out.stderr


def test_the_shipped_three_finger_grasps_are_balanced(cli) -> None:
    for f in ("three_fingers_ideal", "three_finger", "stable_grasp_vertical"):
        out = cli("validate", str(ROOT / "experiments" / f"{f}.yaml"))
        assert out.returncode == 0 and "equilibrium" not in out.stderr, (f, out.stderr)
