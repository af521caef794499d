"""Every shipped experiment meets its own `expect:` on its own backend, over several seeds (not
only its own seed 7); a slippery block fails stable_grasp naming `grasp_held`."""

from __future__ import annotations

import pytest

from coopgrasp.analysis.summary import run_claims
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT

pytestmark = pytest.mark.slow

#: (experiment, seeds): the pybullet ones take a minute a run here, so two seeds each
CASES = [
    ("ideal_grasp", (1, 2, 3)),
    ("one_finger", (1, 2, 3)),
    ("three_fingers_ideal", (1, 2, 3)),
    ("stable_grasp", (1, 3)),
    ("transport", (1, 3)),
    ("three_finger", (1, 3)),
    ("stable_grasp_vertical", (1,)),
]


@pytest.mark.parametrize(
    ("name", "seed"), [(name, seed) for name, seeds in CASES for seed in seeds]
)
def test_shipped_experiment_meets_its_claims(registries, name: str, seed: int) -> None:
    loaded = load_experiment(ROOT / "experiments" / f"{name}.yaml", registries, [f"seed={seed}"])
    assert loaded.model.expect.any, f"{name} declares no claims"
    runtime = build(loaded, registries)
    result = run(runtime)
    assert result.status == "completed", result.error
    claims = run_claims(runtime, result)
    unmet = [f"{c.name}: {c.figure}" for c in claims if not c.passed]
    assert not unmet, unmet


def test_a_slippery_block_fails_stable_grasp_naming_grasp_held(cli) -> None:
    out = cli(
        "run",
        str(ROOT / "experiments" / "stable_grasp.yaml"),
        "-q",
        "--no-log",
        "--set",
        "object.friction=0.1",
    )
    assert out.returncode == 1
    unmet = out.stderr.split("does not meet its claims")[1]
    assert "grasp_held (lost at" in unmet  # the loop's grasp.lost event or the drop


@pytest.mark.parametrize("backend", ["pybullet", "mujoco"])
@pytest.mark.parametrize("stiffness", [400.0, 1600.0], ids=["half", "twice"])
def test_stable_grasp_meets_its_claims_over_its_declared_stiffness(
    registries, backend: str, stiffness: float
) -> None:
    # the claims' time bounds follow from tau at the softest declared K_o (uncertain:), not
    # from the nominal 800 N/m: at 400 N/m the block used to fail `settling` (16.5 s > 15 s)
    loaded = load_experiment(
        ROOT / "experiments" / "stable_grasp.yaml",
        registries,
        [f"object.stiffness_n_per_m={stiffness!r}"],
        backend,
    )
    k_lo, k_hi = loaded.model.uncertain.stiffness_n_per_m
    assert k_lo == 400.0 and k_hi == 1600.0  # 0.5x and 2x of the nominal
    runtime = build(loaded, registries)
    result = run(runtime)
    assert result.status == "completed", result.error
    claims = run_claims(runtime, result)
    unmet = [f"{c.name}: {c.figure}" for c in claims if not c.passed]
    assert not unmet, unmet


def test_the_readmes_soft_block_example_says_settling_is_not_judged(cli) -> None:
    # README: K_o = 300 N/m (outside the declared range) for 20 s: tau = 5.56 s puts the
    # settling bound 5 tau = 27.8 s after contact (1.85 s), at 29.7 s: past the run's end
    out = cli(
        "run",
        str(ROOT / "experiments" / "stable_grasp.yaml"),
        "--no-log",
        "--set",
        "object.stiffness_n_per_m=300",
        "--duration",
        "20",
    )
    assert out.returncode == 0, out.stderr
    text = " ".join((out.stdout + out.stderr).split())  # the console wraps
    assert "skip settling: not judged: the run ends at 20.00 s, before its bound 29.67 s" in text
    assert "outside the declared [400, 1600] N/m" in text
