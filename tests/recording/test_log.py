"""The first log, read back with the official MCAP reader and the mcap-ros2-support decoder."""

from __future__ import annotations

import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT


def test_log_holds_every_tick_the_events_and_the_resolved_yaml(registries, tmp_path) -> None:
    loaded = load_experiment(
        ROOT / "experiments" / "ideal_grasp.yaml",
        registries,
        ["duration_s=1.5", "events[0].t_s=1.0"],
    )
    runtime = build(loaded, registries)
    log = tmp_path / "run.mcap"
    result = run(runtime, log_path=log)
    assert result.status == "completed"
    n = runtime.experiment.n_ticks

    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.name for s in summary.schemas.values()}
        assert "coopgrasp_msgs/msg/ControllerState" in schemas
        counts = {
            summary.channels[cid].topic: c
            for cid, c in summary.statistics.channel_message_counts.items()
        }
        for robot in ("parallel", "serial"):
            assert counts[f"/{robot}/controller_state"] == n
            assert counts[f"/{robot}/force"] == n
        assert counts["/object/pose"] == n and counts["/grasp"] == n
        assert counts["/events"] == 2

        last_t = -1
        state_rows = []
        for _schema, _channel, message, decoded in reader.iter_decoded_messages(
            topics=["/serial/controller_state"]
        ):
            assert message.log_time > last_t
            last_t = message.log_time
            state_rows.append(decoded)
        assert len(state_rows) == n
        k = n - 1
        assert state_rows[k].force_n == runtime.history.force[k, 1]
        assert state_rows[k].offset_m == runtime.history.x_r[k, 1]
        assert state_rows[k].desired.x == runtime.history.x_d[k, 1, 0]
        assert (
            state_rows[k].header.stamp.sec * 10**9 + state_rows[k].header.stamp.nanosec
            == runtime.history.t_ns[k]
        )

        events = [d for _, _, _, d in reader.iter_decoded_messages(topics=["/events"])]
        assert [e.status[0].name for e in events] == ["push_object.start", "push_object.end"]
        values = {kv.key: kv.value for kv in events[0].status[0].values}
        assert values["force_n"] == "[-0.6, 0, 0]"

        attachments = {a.name: a for a in reader.iter_attachments()}
        resolved = yaml.safe_load(attachments["experiment.yaml"].data)
        assert resolved == runtime.experiment.model_dump(mode="json")
        assert resolved["duration_s"] == 1.5  # the override, not the file's value
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["coopgrasp"]["experiment"] == "ideal_grasp"
        assert meta["coopgrasp"]["backend"] == "ideal"


def _log_arrays(path) -> dict:
    import numpy as np

    from coopgrasp.recording.reader import read_log

    d = read_log(path)
    columns = (d.t_ns, d.force, d.force_true, d.x_r, d.x, d.x_c, d.object, d.separation)
    names = ("t_ns", "force", "force_true", "x_r", "x", "x_c", "object", "separation")
    return {"count": d.count, **{n: np.asarray(c) for n, c in zip(names, columns, strict=True)}}


def test_a_ring_history_writes_the_log_a_whole_one_writes(registries, tmp_path) -> None:
    """A History that keeps 0.3 s (`coopgrasp run`'s ring: it wraps ten times here, and the
    writer process reads its rows while the loop writes the next) gives the same log."""
    import numpy as np

    from coopgrasp.recording.tools import log_info

    loaded = load_experiment(
        ROOT / "experiments" / "ideal_grasp.yaml",
        registries,
        [
            "duration_s=3",
            "events[0].t_s=2.0",
            "recording.history_s=0.3",
            "recording.flush_period_s=0.05",
        ],
    )
    logs = {}
    for ring in (False, True):
        runtime = build(loaded, registries, ring=ring)
        assert runtime.history.ring == ring and runtime.history.rows == (300 if ring else 3000)
        logs[ring] = tmp_path / f"{ring}.mcap"
        assert run(runtime, log_path=logs[ring]).status == "completed"
    whole, ringed = _log_arrays(logs[False]), _log_arrays(logs[True])
    assert whole["count"] == ringed["count"] == 3000
    for name, values in whole.items():
        assert np.array_equal(values, ringed[name], equal_nan=True), name
    a, b = log_info(logs[False]), log_info(logs[True])
    assert a.topics == b.topics and a.finalized and b.finalized
