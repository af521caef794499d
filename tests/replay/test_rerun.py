"""Replay's pure parts: the entity tree built from the logged transforms, and a short replay."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from coopgrasp.replay.rerun import _entity_paths, replay
from tests.conftest import ROOT


def test_entity_paths_follow_the_tf_tree_from_the_world() -> None:
    edges = [
        ("world", "serial/base_link"),
        ("serial/base_link", "serial/link1"),
        ("serial/link1", "serial/tip"),
        ("world", "object"),
    ]
    paths = _entity_paths(edges)
    assert paths["serial/tip"] == "world/serial_base_link/serial_link1/serial_tip"
    assert paths["object"] == "world/object"
    # a frame whose parent is unknown hangs from the world
    assert _entity_paths([("ghost", "orphan")])["orphan"] == "world/ghost/orphan"


def test_a_short_log_replays_to_an_rrd(cli, tmp_path) -> None:
    log = tmp_path / "one.mcap"
    ran = cli(
        "run", ROOT / "experiments" / "one_finger.yaml", "--out", log, "--duration", "2", "-q"
    )
    assert ran.returncode == 0, ran.stderr
    out = replay(log, tmp_path / "one.rrd")
    assert out is not None and out.stat().st_size > 1000


@pytest.mark.slow
def test_the_rrd_holds_every_tick_of_every_series(cli, tmp_path) -> None:
    """Nothing decimated: every plotted series, the object, the force arrows and every moving
    link hold one row per logged tick (per /tf message for the links), at the log's times, and
    the plotted values are the logged ones."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    from coopgrasp.recording.tools import log_info
    from coopgrasp.replay.rerun import _entity_paths, plot_series, read_replay

    log = tmp_path / "stable.mcap"
    ran = cli(
        "run", ROOT / "experiments" / "stable_grasp.yaml", "--out", log, "--duration", "3", "-q"
    )
    assert ran.returncode == 0, ran.stderr
    rrd = replay(log, tmp_path / "stable.rrd")
    data = read_replay(log)
    topics = log_info(log).topics  # the official message counts
    assert data.count == topics["/parallel/controller_state"][1] == 3000
    assert data.tf is not None and data.tf.t_ns.size == topics["/tf"][1] == 300

    times: dict[str, list[np.ndarray]] = defaultdict(list)
    values: dict[str, list[np.ndarray]] = defaultdict(list)
    for chunk in RrdReader(rrd).stream():
        if chunk.is_static or "time" not in chunk.timeline_names:
            continue
        batch = chunk.to_record_batch()
        entity = chunk.entity_path.lstrip("/")
        times[entity].append(np.asarray(batch.column("time").cast(pa.int64())))
        scalars = [n for n in batch.schema.names if n.endswith("Scalars:scalars")]
        if scalars:
            values[entity].append(np.asarray(batch.column(scalars[0]).flatten()))

    expected = {"world/object": data.t_ns}
    expected |= {f"world/forces/{name}": data.t_ns for name in data.robot_names}
    plots = plot_series(data.robot_names, True, data)
    expected |= {entity: data.t_ns for entity, *_ in plots}
    edges = [(s["parent"], s["child"]) for s in data.tf.static]
    paths = _entity_paths(edges + list(zip(data.tf.parents, data.tf.children, strict=True)))
    links = [paths[c] for c in data.tf.children if c != "object"]
    assert len(links) >= 4
    expected |= {link: data.tf.t_ns for link in links}
    for entity, t_ns in expected.items():
        assert entity in times, entity
        got = np.concatenate(times[entity])
        order = np.argsort(got, kind="stable")
        assert np.array_equal(got[order], t_ns), entity
        if entity in values:
            plotted = np.concatenate(values[entity])[order]
            want = next(v for e, _, _, _, v in plots if e == entity)(data)
            assert np.allclose(plotted, want, equal_nan=True), entity
    assert {e for e, *_ in plots} <= set(values)
