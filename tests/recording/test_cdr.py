"""The vectorised CDR encoder is byte-identical to mcap-ros2-support's for every fixed type."""

from __future__ import annotations

import numpy as np
import pytest
from mcap_ros2._dynamic import serialize_dynamic

from coopgrasp.recording.cdr import FixedLayout
from coopgrasp.recording.ros2msg import schema_name, schema_text

TF_PROTO = {
    "transforms": [
        {"header": {"frame_id": "parallel/base_link"}, "child_frame_id": "parallel/left_proximal"},
        {"header": {"frame_id": "parallel/left_proximal"}, "child_frame_id": "p/ld"},
        {"header": {"frame_id": "world"}, "child_frame_id": "object"},
    ]
}
JOINTS = {
    "header": {"frame_id": ""},
    "name": ["serial/joint1", "j2", "joint_3"],
    "position": [0] * 3,
    "velocity": [0] * 3,
    "effort": [0] * 3,
}
COMMAND = {
    "header": {"frame_id": ""},
    "name": ["a", "bb"],
    "position": [0] * 2,
    "velocity": [],
    "effort": [],
}


def _nest(flat: dict[str, object], proto: dict) -> dict:
    """Dotted columns + the prototype's strings -> the nested message the reference encoder takes."""
    import copy

    out = copy.deepcopy(proto)
    for path, value in flat.items():
        node = out
        *parents, leaf = path.split(".")
        for p in parents:
            key = int(p) if p.isdigit() else p
            node = node[key] if isinstance(node, list) else node.setdefault(key, {})
        if isinstance(node, list):
            node[int(leaf)] = value
        else:
            node[leaf] = value
    return out


@pytest.mark.parametrize(
    ("msg_type", "proto"),
    [
        ("coopgrasp_msgs/ControllerState", {"header": {"frame_id": "world"}}),
        ("geometry_msgs/WrenchStamped", {"header": {"frame_id": "serial/sensor"}}),
        ("geometry_msgs/PoseStamped", {"header": {"frame_id": "w"}}),
        ("coopgrasp_msgs/GraspState", {"header": {"frame_id": "world!"}}),
        ("coopgrasp_msgs/LoopTiming", {"header": {"frame_id": "world"}}),
        ("sensor_msgs/JointState", JOINTS),
        ("sensor_msgs/JointState", COMMAND),
        ("tf2_msgs/TFMessage", TF_PROTO),
    ],
)
def test_batch_encoding_matches_the_reference_encoder(msg_type, proto) -> None:
    rng = np.random.default_rng(3)
    layout = FixedLayout(msg_type, proto)
    n = 17
    columns: dict[str, np.ndarray] = {}
    for name in layout.fields:
        kind = layout.dtype.fields[name][0].kind
        if kind == "f":
            columns[name] = rng.normal(size=n) * 10.0 ** rng.integers(-6, 6)
        else:
            columns[name] = rng.integers(0, 2**31 - 1, size=n)
    data = layout.encode(columns, n)
    name = schema_name(msg_type)
    encoder = serialize_dynamic(name, schema_text(msg_type))[name]
    for k, chunk in enumerate(layout.split(data)):
        message = _nest({f: columns[f][k].item() for f in layout.fields}, proto)
        assert chunk == encoder(message), f"message {k} differs"
    back = layout.decode(data)
    for f in layout.fields:
        assert np.array_equal(back[f], columns[f])


def test_a_free_string_or_an_unsized_sequence_is_refused() -> None:
    with pytest.raises(ValueError, match="fixed value"):
        FixedLayout("geometry_msgs/PoseStamped", {})
    with pytest.raises(ValueError, match="fixed length"):
        FixedLayout("tf2_msgs/TFMessage", {})
