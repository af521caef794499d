"""The vectorised CDR encoder is byte-identical to mcap-ros2-support's for every fixed type."""

from __future__ import annotations

import numpy as np
import pytest
from mcap_ros2._dynamic import serialize_dynamic

from coopgrasp.recording.cdr import FixedLayout
from coopgrasp.recording.ros2msg import schema_name, schema_text


def _nest(flat: dict[str, object]) -> dict:
    out: dict = {}
    for path, value in flat.items():
        node = out
        *parents, leaf = path.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return out


@pytest.mark.parametrize(
    ("msg_type", "strings"),
    [
        ("coopgrasp_msgs/ControllerState", {"header.frame_id": "world"}),
        ("geometry_msgs/WrenchStamped", {"header.frame_id": "serial/sensor"}),
        ("geometry_msgs/PoseStamped", {"header.frame_id": "w"}),
        ("coopgrasp_msgs/GraspState", {"header.frame_id": "world!"}),
    ],
)
def test_batch_encoding_matches_the_reference_encoder(msg_type, strings) -> None:
    rng = np.random.default_rng(3)
    layout = FixedLayout(msg_type, strings)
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
        flat = {f: columns[f][k].item() for f in layout.fields}
        flat.update(strings)
        assert chunk == encoder(_nest(flat)), f"message {k} differs"


def test_an_array_type_or_a_free_string_is_refused() -> None:
    with pytest.raises(ValueError, match="array"):
        FixedLayout("diagnostic_msgs/DiagnosticArray", {"header.frame_id": "w"})
    with pytest.raises(ValueError, match="fixed value"):
        FixedLayout("geometry_msgs/PoseStamped", {})
