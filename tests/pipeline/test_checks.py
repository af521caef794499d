"""`coopgrasp validate` warns, with the figure, when the one-tick-delay bound is broken."""

from __future__ import annotations

from tests.conftest import ROOT

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")


def test_the_shipped_gains_are_inside_the_bound(cli) -> None:
    out = cli("validate", IDEAL, str(ROOT / "experiments" / "one_finger.yaml"))
    assert out.returncode == 0 and "warning" not in out.stderr


def test_a_broken_delay_bound_is_a_located_warning_with_its_figure(cli) -> None:
    # mean gain 0.015 m/(N s): alpha G K_o = 1.2 against 1 - G K_o dt/2 = 0.994
    out = cli(
        "validate",
        IDEAL,
        "--set",
        "robots.parallel.controller.gamma=0.01",
        "--set",
        "robots.serial.controller.gamma=0.02",
    )
    assert out.returncode == 0, out.stderr  # a warning, not an error
    assert "warning: robots.parallel.controller.gamma:" in out.stderr
    assert "alpha G K_o = 1.2 and 1 - G K_o dt/2 = 0.994" in out.stderr
    assert "the mean gain G = 0.015" in out.stderr and "lower gamma or alpha" in out.stderr


def test_one_finger_against_a_fixed_object_uses_its_own_gain(cli) -> None:
    out = cli(
        "validate",
        str(ROOT / "experiments" / "one_finger.yaml"),
        "--set",
        "robots.finger.controller.gamma=0.013",
    )
    assert out.returncode == 0
    assert "G = 0.013 m/(N s) of finger" in out.stderr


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
