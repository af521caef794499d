"""The object's true pose in the log, orientation included (/object/pose, /tf world->object),
and each true contact (/<robot>/contact_true): decoded with the standard ROS 2 decoder."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coopgrasp.recording.fastread import decoder_for, read_messages
from coopgrasp.recording.reader import read_log
from tests.conftest import ROOT


def _decoded(log, topic: str) -> list:
    msgs = read_messages(log, {topic})
    decode = decoder_for(msgs, topic)
    return [decode(raw) for raw in msgs.data[topic]]


def test_ideal_backend_logs_identity_orientation_and_frictionless_contacts(cli, tmp_path) -> None:
    log = tmp_path / "one.mcap"
    out = cli(
        "run", ROOT / "experiments" / "one_finger.yaml", "--out", log, "-q", "--duration", "3"
    )
    assert out.returncode == 0, out.stderr
    poses = _decoded(log, "/object/pose")
    q = poses[-1].pose.orientation
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)  # the ideal object never rotates
    contacts = _decoded(log, "/finger/contact_true")
    data = read_log(log)
    normal = np.array([c.wrench.force.z for c in contacts])
    np.testing.assert_array_equal(normal, data.force_true[:, 0])  # the spring's force
    assert np.all(np.array([c.wrench.force.x for c in contacts]) == 0.0)  # no friction model


@pytest.mark.slow
def test_pybullet_logs_the_blocks_tilt_and_the_cone_use(cli, tmp_path) -> None:
    """stable_grasp's block tilts a few tenths of a degree in the pinch: /object/pose and the
    /tf world->object carry that rotation, the report draws it and the cone use."""
    log = tmp_path / "sg.mcap"
    out = cli(
        "run", ROOT / "experiments" / "stable_grasp.yaml", "--out", log, "-q", "--duration", "4"
    )
    # (the claims are for the whole run: four seconds do not meet them)
    assert "Traceback" not in out.stderr
    poses = _decoded(log, "/object/pose")
    quat = np.array(
        [
            [p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w]
            for p in poses
        ]
    )
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-9)
    tilt = np.degrees(2 * np.arccos(np.clip(np.abs(quat @ quat[0]), 0, 1)))
    assert tilt.max() > 0.05  # non-identity: the block turns in the fingers
    tfs = _decoded(log, "/tf")
    last = next(tr for tr in tfs[-1].transforms if tr.child_frame_id == "object")
    stamp = tfs[-1].transforms[0].header.stamp
    t_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
    data = read_log(log)
    k = int(np.searchsorted(data.t_ns, t_ns))
    r = last.transform.rotation
    np.testing.assert_allclose([r.x, r.y, r.z, r.w], data.object_quat[k], atol=1e-12)
    np.testing.assert_allclose(data.object_quat, quat, atol=0)
    rep = cli("report", log, "--out", tmp_path / "rep")
    metrics = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    # the report splits the rotation into the grasp axis's tilt and the spin about it: neither
    # is more than the whole rotation, and together they make it up (to first order)
    whole = tilt.max()
    assert 0 < metrics["max_tilt_deg"] <= whole * (1 + 1e-9)
    assert 0 <= metrics["max_spin_deg"] <= whole * (1 + 1e-9)
    assert np.hypot(metrics["max_tilt_deg"], metrics["max_spin_deg"]) >= whole * (1 - 1e-3)
    cone = {c["robot"]: c for c in metrics["friction_cone"]}
    assert set(cone) == {"parallel", "serial"}
    assert all(0 < c["max_fraction"] <= 1.0 + 1e-6 for c in cone.values())
    assert {"object_pose.png", "friction_cone.png"} <= {
        p.name for p in (tmp_path / "rep").iterdir()
    }
    assert "friction cone used while holding" in rep.stdout
