"""The compiled /tf batch equals the recorder's Pinocchio reference (RobotTf.columns): the
closure solved from the same warm start, every movable joint's parent -> child transform."""

from __future__ import annotations

import numpy as np
import pytest

from coopgrasp import native
from coopgrasp.config.load import load_robot_spec
from coopgrasp.recording.recorder import RobotLog
from coopgrasp.recording.tf import RobotTf
from tests.conftest import ROOT

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())


@pytest.mark.parametrize("robot", ["planar_3r", "five_bar"])
def test_tf_batch_equals_pinocchio(robot: str) -> None:
    spec = load_robot_spec(ROOT / "robots" / robot / "robot.yaml").model
    log = RobotLog(robot, list(spec.actuated_joints), spec, (0.1, 0.2, 0.0), (0.0, 0.0, 0.4))
    urdf = (ROOT / "robots" / robot / f"{robot}.urdf").read_text()
    tf = RobotTf(log, urdf)
    assert tf.native is not None
    rng = np.random.default_rng(3)
    home = tf.kin.home_q[tf.kin.act]
    q_rows = home + rng.normal(0, 0.1, (500, home.size))
    fast: dict = {}
    tf.batch_columns(q_rows, 0, fast)
    ref: dict = {k: [] for k in fast}
    for q in q_rows:
        tf.columns(q, 0, ref)
    assert len(fast) == 7 * len(tf.movable) > 0
    for key, values in ref.items():
        assert np.abs(np.asarray(values) - fast[key]).max() <= 1e-9, key
