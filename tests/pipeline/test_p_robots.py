"""Nothing assumes two robots: one finger against a fixed object and three fingers at 120
degrees around a free one run, report and replay; the ideal object moves in the fingers' span."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from coopgrasp.backends.ideal import motion_basis
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build, grasp_pair
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT

C, S = -0.5, math.sqrt(3) / 2


def test_the_object_moves_in_the_span_of_the_approach_directions() -> None:
    pinch = motion_basis(np.array([[1.0, 0, 0], [-1.0, 0, 0]]))
    assert pinch.shape == (1, 3) and np.array_equal(pinch[0], [1.0, 0, 0])
    tri = motion_basis(np.array([[1.0, 0, 0], [C, S, 0], [C, -S, 0]]))
    assert tri.shape == (2, 3)
    np.testing.assert_allclose(tri @ tri.T, np.eye(2), atol=1e-12)
    assert abs(tri[:, 2]).max() == 0  # the fingers' plane
    assert motion_basis(np.eye(3)).shape == (3, 3)


def test_grasp_pairs() -> None:
    x, y = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    assert grasp_pair([x, -x]) == (0, 1)
    assert grasp_pair([y, x, -x]) == (1, 2)
    assert grasp_pair([x]) is None
    assert grasp_pair([x, np.array([C, S, 0]), np.array([C, -S, 0])]) is None


def test_three_fingers_balance_their_forces_and_hold(registries) -> None:
    loaded = load_experiment(ROOT / "experiments" / "three_fingers_ideal.yaml", registries)
    runtime = build(loaded, registries)
    result = run(runtime)
    assert result.status == "completed"
    h = runtime.history
    k = h.count
    # the last second: every force within 1 % of F_r, equal to each other
    last = h.force_true[k - 1000 : k]
    assert np.all(abs(last - 1.0) < 0.01)
    assert np.isnan(h.separation[:k]).all()  # no opposing pair: no H
    # the push along (0.3, 0.2) moved the object in the plane, and only there
    moved = h.object[k - 1] - h.object[0]
    assert abs(moved[2]) == 0 and np.linalg.norm(moved[:2]) > 0
    # each contact point sits inside the cube's support along its approach
    assert np.all(h.gap[k - 1] < 0.0342)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["one_finger", "three_fingers_ideal"])
def test_one_and_three_robot_experiments_run_report_and_replay(cli, tmp_path, name) -> None:
    log = tmp_path / f"{name}.mcap"
    ran = cli("run", ROOT / "experiments" / f"{name}.yaml", "--out", log, "-q", cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr
    rep = cli("report", log, "--out", tmp_path / "rep")
    assert rep.returncode == 0, rep.stderr
    metrics = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert len(metrics["forces"]) == (1 if name == "one_finger" else 3)
    for f in metrics["forces"]:
        assert f["settling_time_s"] is not None
    saved = cli("replay", log, "--save", tmp_path / "x.rrd")
    assert saved.returncode == 0, saved.stderr
    assert (tmp_path / "x.rrd").stat().st_size > 0
