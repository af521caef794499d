"""experiments/three_finger.yaml (three arms around a cylinder, pybullet) and
experiments/stable_grasp_vertical.yaml (gravity in the robots' plane) run, report and replay
with their own `expect:`; the cylinder shape on the ideal backend."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from coopgrasp.config.load import load_experiment
from coopgrasp.config.schema import BoxShape, CylinderShape
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT


def test_cylinder_support_function() -> None:
    cyl = CylinderShape(type="cylinder", radius_m=0.025, height_m=0.06)
    c, s = -0.5, math.sqrt(3) / 2
    for d in [(1.0, 0.0, 0.0), (c, s, 0.0), (c, -s, 0.0)]:
        assert cyl.half_extent_along(d) == pytest.approx(0.025)  # any direction in the plane
    assert cyl.half_extent_along((0.0, 0.0, 1.0)) == pytest.approx(0.03)
    assert cyl.half_extents_m() == (0.025, 0.025, 0.03)
    box = BoxShape(size_m=(0.05, 0.05, 0.05))
    assert box.half_extent_along((c, s, 0.0)) == pytest.approx(0.025 * (0.5 + s))  # corners


def test_three_fingers_hold_a_cylinder_on_the_ideal_backend(registries) -> None:
    """three_fingers_ideal with a cylinder: every contact point ends one radius from the axis."""
    loaded = load_experiment(
        ROOT / "experiments" / "three_fingers_ideal.yaml",
        registries,
        ["object.shape={type: cylinder, radius_m: 0.025, height_m: 0.05}", "duration_s=11"],
    )
    runtime = build(loaded, registries)
    assert run(runtime).status == "completed"
    h = runtime.history
    k = h.count
    assert np.all(abs(h.force_true[k - 500 : k] - 1.0) < 0.01)
    # the spring's depth: 1 N at 800 N/m = 1.25 mm inside the radius
    np.testing.assert_allclose(h.gap[k - 1], 0.025 - 1.0 / 800, atol=2e-5)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["three_finger", "stable_grasp_vertical"])
def test_new_experiments_meet_their_claims_report_and_replay(cli, tmp_path, name) -> None:
    log = tmp_path / f"{name}.mcap"
    ran = cli("run", ROOT / "experiments" / f"{name}.yaml", "--out", log, "-q", cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr
    rep = cli("report", log, "--out", tmp_path / "rep")
    assert rep.returncode == 0, rep.stderr
    claims = json.loads((tmp_path / "rep" / "claims.json").read_text())
    assert claims and all(c["passed"] for c in claims), claims
    names = {c["name"] for c in claims}
    assert {"grasp_held", "true_force"} <= names
    metrics = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    if name == "three_finger":  # all forces at F_r +- 5 %, held against gravity
        assert len(metrics["forces"]) == 3
        for f in metrics["forces"]:
            assert abs(f["final_true_force_n"] - 1.0) < 0.05
        assert metrics["grasp_held"] and metrics["slip_m"] < 0.005
    saved = cli("replay", log, "--save", tmp_path / "x.rrd")
    assert saved.returncode == 0, saved.stderr
    assert (tmp_path / "x.rrd").stat().st_size > 0
