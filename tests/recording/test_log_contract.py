"""The log contract (docs/log-format.md), read with none of our code: the official MCAP reader
with mcap-ros2-support, the rosbags library, and Rerun's own MCAP import."""

from __future__ import annotations

import shutil
import subprocess
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT

PER_TICK = {
    "controller_state": "coopgrasp_msgs/msg/ControllerState",
    "force": "geometry_msgs/msg/WrenchStamped",
    "force_true": "geometry_msgs/msg/WrenchStamped",
    "joint_states": "sensor_msgs/msg/JointState",
    "joint_command": "sensor_msgs/msg/JointState",
}


@pytest.fixture(scope="module")
def stable_log(tmp_path_factory) -> tuple[Path, object]:
    """3 s of stable_grasp in pybullet, recorded (the push moved into the run)."""
    from coopgrasp.builtins import default_registries

    registries = default_registries(plugins=False)
    loaded = load_experiment(
        ROOT / "experiments/stable_grasp.yaml", registries, ["duration_s=3", "events[1].t_s=2.5"]
    )
    runtime = build(loaded, registries)
    log = tmp_path_factory.mktemp("log") / "stable.mcap"
    assert run(runtime, log_path=log).status == "completed"
    return log, runtime


@pytest.mark.slow
def test_every_topic_decodes_with_the_official_reader(stable_log) -> None:
    log, runtime = stable_log
    n = runtime.experiment.n_ticks
    decoded: dict[str, list] = defaultdict(list)
    types: dict[str, str] = {}
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, msg in reader.iter_decoded_messages():
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            types[channel.topic] = schema.name
            decoded[channel.topic].append((message.log_time, msg))
        attachments = {a.name: a.data for a in reader.iter_attachments()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    for robot in ("parallel", "serial"):
        for suffix, msg_type in PER_TICK.items():
            topic = f"/{robot}/{suffix}"
            assert types[topic] == msg_type
            assert len(decoded[topic]) == n, topic
            stamps = [t for t, _ in decoded[topic]]
            assert stamps == sorted(stamps) and len(set(stamps)) == n  # monotonic, one per tick
        assert types[f"/{robot}/robot_description"] == "std_msgs/msg/String"
        urdf = decoded[f"/{robot}/robot_description"][0][1].data
        assert f'link name="{robot}/base_link"' in urdf
    joints = decoded["/serial/joint_states"][-1][1]
    assert list(joints.name) == ["serial/joint1", "serial/joint2", "serial/joint3"]
    assert np.allclose(joints.position, runtime.history.q[1][n - 1])
    assert np.allclose(
        decoded["/serial/joint_command"][-1][1].position, runtime.history.q_d[1][n - 1]
    )
    # one tick, one time stamp on every per-tick topic
    k = n // 2
    t_k = decoded["/parallel/controller_state"][k][0]
    for topic in ("/serial/force", "/object/pose", "/grasp", "/parallel/joint_states"):
        assert decoded[topic][k][0] == t_k
        hdr = decoded[topic][k][1].header.stamp
        assert hdr.sec * 10**9 + hdr.nanosec == t_k
    # tf at 100 Hz: every movable link of both robots and the object
    tf = decoded["/tf"]
    assert len(tf) == n // 10
    frames = {tr.child_frame_id for tr in tf[0][1].transforms}
    assert {"parallel/left_proximal", "parallel/right_distal", "serial/link3", "object"} <= frames
    static = {
        (tr.header.frame_id, tr.child_frame_id) for tr in decoded["/tf_static"][0][1].transforms
    }
    assert ("world", "parallel/base_link") in static and (
        "serial/link3",
        "serial/fingertip",
    ) in static
    # events, metadata, attachments
    names = [s.name for _, m in decoded["/events"] for s in m.status]
    assert names == ["withdraw_support", "push_object.start", "push_object.end"]
    assert yaml.safe_load(attachments["experiment.yaml"]) == runtime.experiment.model_dump(
        mode="json"
    )
    assert {"parallel.urdf", "serial.urdf"} <= set(attachments)
    assert meta["coopgrasp"]["seed"] == "7" and meta["coopgrasp"]["backend"] == "pybullet"


def test_tf_chain_reproduces_the_fingertip_position(stable_log) -> None:
    """Composing /tf_static and /tf from world to the fingertip lands on the logged X."""
    import pinocchio as pin

    log, runtime = stable_log
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        static = next(m for _, c, _, m in reader.iter_decoded_messages(topics=["/tf_static"]))
        last = None
        for _, _, message, msg in reader.iter_decoded_messages(topics=["/tf"]):
            last = (message.log_time, msg)
    edges = {}
    for tr in [*static.transforms, *last[1].transforms]:
        t, q = tr.transform.translation, tr.transform.rotation
        edges[tr.child_frame_id] = (
            tr.header.frame_id,
            pin.SE3(pin.Quaternion(q.w, q.x, q.y, q.z).matrix(), np.array([t.x, t.y, t.z])),
        )
    pose = pin.SE3.Identity()
    frame = "serial/fingertip"
    while frame != "world":
        parent, rel = edges[frame]
        pose = rel * pose
        frame = parent
    k = int(last[0] // 1_000_000)  # 1 kHz ticks
    h = runtime.history
    contact = pose.translation + 0.008 * np.array([-1.0, 0.0, 0.0])  # tip radius along the approach
    assert np.allclose(contact, h.x[k, 1], atol=1e-6)


def test_every_frame_a_force_topic_names_is_published(stable_log) -> None:
    """The wrenches' frames are on /tf or /tf_static (Foxglove and RViz draw them there): the
    sensor frame at the fingertip's X with its z axis along the approach, the contact frame on
    it."""
    import pinocchio as pin

    log, runtime = stable_log
    frames: set[str] = set()
    published: set[str] = set()
    sensor_tf = {}
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages():
            if channel.topic in ("/tf", "/tf_static"):
                for tr in msg.transforms:
                    published.add(tr.child_frame_id)
                    if tr.child_frame_id.endswith("/sensor"):
                        sensor_tf[tr.child_frame_id] = (message.log_time, tr)
            elif hasattr(msg, "wrench"):
                frames.add(msg.header.frame_id)
    assert {"parallel/sensor", "serial/sensor", "parallel/contact", "serial/contact"} <= frames
    assert frames <= published
    h = runtime.history
    for i, ch in enumerate(runtime.channels):
        t_ns, tr = sensor_tf[f"{ch.name}/sensor"]
        k = int(t_ns // 1_000_000)
        t, q = tr.transform.translation, tr.transform.rotation
        assert tr.header.frame_id == "world"
        assert np.allclose([t.x, t.y, t.z], h.x[k, i], atol=1e-12)
        z = pin.Quaternion(q.w, q.x, q.y, q.z).matrix()[:, 2]
        assert np.allclose(z, ch.approach, atol=1e-12)


def test_sensor_rotation_takes_z_to_any_approach() -> None:
    import pinocchio as pin
    from hypothesis import given
    from hypothesis import strategies as st

    from coopgrasp.recording.recorder import sensor_rotation

    unit = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 1e-3)

    @given(unit)
    def check(v: tuple[float, float, float]) -> None:
        x, y, z, w = sensor_rotation(v)
        R = pin.Quaternion(w, x, y, z).matrix()
        assert np.allclose(R[:, 2], np.asarray(v) / np.linalg.norm(v), atol=1e-9)

    check()
    for v in ((0, 0, 1), (0, 0, -1), (1, 0, 0), (-1, 0, 0)):
        check.hypothesis.inner_test(v)


def test_rosbags_reads_every_topic(stable_log) -> None:
    from rosbags.highlevel import AnyReader

    log, runtime = stable_log
    counts: dict[str, int] = defaultdict(int)
    with AnyReader([log]) as reader:
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] += 1
            if conn.topic == "/parallel/controller_state":
                assert msg.force_ref_n == 1.0
    n = runtime.experiment.n_ticks
    assert counts["/parallel/controller_state"] == n and counts["/serial/joint_states"] == n
    assert counts["/tf"] == n // 10 and counts["/events"] == 3


def _rerun(*args: str) -> subprocess.CompletedProcess:
    exe = shutil.which("rerun") or str(Path(__import__("sys").executable).parent / "rerun")
    return subprocess.run(
        [exe, *args], capture_output=True, text=True, stdin=subprocess.DEVNULL, timeout=300
    )


def test_rerun_imports_the_log_natively_with_robot_geometry(stable_log, tmp_path) -> None:
    log, _ = stable_log
    rrd = tmp_path / "x.rrd"
    conv = _rerun("mcap", "convert", str(log), "-o", str(rrd))
    assert conv.returncode == 0, conv.stderr
    verify = _rerun("rrd", "verify", str(rrd))
    assert verify.returncode == 0, verify.stderr
    stats = _rerun("rrd", "stats", str(rrd))
    assert stats.returncode == 0, stats.stderr
    text = stats.stdout + stats.stderr
    assert "visual_geometries" in text and "/tf" in text  # link geometry from robot_description
    assert "fingertip" in text


def test_coopgrasp_replay_writes_a_valid_rrd(stable_log, tmp_path, cli) -> None:
    log, _ = stable_log
    out = tmp_path / "y.rrd"
    proc = cli("replay", log, "--save", out)
    assert proc.returncode == 0, proc.stderr
    verify = _rerun("rrd", "verify", str(out))
    assert verify.returncode == 0, verify.stderr
    stats = _rerun("rrd", "stats", str(out)).stdout
    for entity in (
        "plots/force/parallel/measured",
        "world/object",
        "world/forces/serial",
        "events",
    ):
        assert entity in stats, entity
