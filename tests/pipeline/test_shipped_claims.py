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
