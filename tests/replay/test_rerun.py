"""Replay's pure parts: the entity tree built from the logged transforms, and a short replay."""

from __future__ import annotations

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
