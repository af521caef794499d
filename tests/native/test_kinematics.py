"""The native kinematic tree equals Pinocchio: placements and LOCAL_WORLD_ALIGNED Jacobians of
every frame, at 1000 random configurations of every robot in robots/ and URDF in tests/data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coopgrasp import native

pin = pytest.importorskip("pinocchio")
pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())

ROOT = Path(__file__).resolve().parents[2]
URDFS = sorted((ROOT / "robots").glob("*/*.urdf")) + sorted(
    (ROOT / "tests" / "data").glob("*.urdf")
)
CONFIGS = 1000


@pytest.mark.parametrize("urdf", URDFS, ids=[p.stem for p in URDFS])
def test_frames_and_jacobians_equal_pinocchio(urdf: Path) -> None:
    from coopgrasp.native.tree import Tree

    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    tree = Tree(model)
    # bounded joints between their limits, continuous ones anywhere on the circle
    lower = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -np.pi)
    upper = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, np.pi)
    model.lowerPositionLimit, model.upperPositionLimit = lower, upper
    pin.seed(1)
    worst_x = worst_j = 0.0
    for _ in range(CONFIGS):
        q = pin.randomConfiguration(model)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        frames, jac = tree.frames(q)
        for f in range(len(model.frames)):
            oMf = data.oMf[f]
            worst_x = max(
                worst_x,
                np.abs(frames[f, :9] - np.asarray(oMf.rotation).ravel()).max(),
                np.abs(frames[f, 9:] - oMf.translation).max(),
            )
            ref = pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)
            worst_j = max(worst_j, np.abs(jac[f] - ref).max())
    assert worst_x < 1e-12 and worst_j < 1e-12, (worst_x, worst_j)


def test_unsupported_joint_is_refused() -> None:
    from coopgrasp.native.tree import Tree, Unsupported

    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(Unsupported, match="Spherical"):
        Tree(model)
