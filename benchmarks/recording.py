"""Recorder throughput (messages/s), its overhead on the loop, and seconds to replay a 60 s log.

Uses the ideal backend (the cheapest loop, so the recorder's share is the largest) and a
60 s pybullet stable_grasp log for the replay figure. Medians of several runs.

    python benchmarks/recording.py [repeats]
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.recording.tools import log_info
from coopgrasp.registry import default_registries
from coopgrasp.replay.rerun import replay

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    registries = default_registries(plugins=False)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        plain, logged, rates = [], [], []
        for i in range(repeats):
            loaded = load_experiment(
                ROOT / "experiments/ideal_grasp.yaml", registries, ["duration_s=20"]
            )
            plain.append(run(build(loaded, registries)).wall_s)
            log = tmp / f"ideal{i}.mcap"
            res = run(build(loaded, registries), log_path=log)
            logged.append(res.wall_s)
            rates.append(log_info(log).messages / res.wall_s)
        ratio = statistics.median(b / a for a, b in zip(plain, logged, strict=True))
        print(
            f"ideal_grasp 20 s: {statistics.median(plain):.2f} s unrecorded, "
            f"{statistics.median(logged):.2f} s recorded -> recording costs {ratio - 1:+.0%} "
            f"of the loop's time; {statistics.median(rates):,.0f} messages/s written"
        )
        loaded = load_experiment(
            ROOT / "experiments/stable_grasp.yaml", registries, ["duration_s=60"]
        )
        log = tmp / "stable60.mcap"
        run(build(loaded, registries), log_path=log)
        times = []
        for i in range(repeats):
            t0 = time.perf_counter()
            replay(log, tmp / f"r{i}.rrd", spawn=False)
            times.append(time.perf_counter() - t0)
        print(
            f"replay of a 60 s stable_grasp log ({log_info(log).messages:,} messages) to .rrd: "
            f"median {statistics.median(times):.2f} s (min {min(times):.2f}, n={repeats})"
        )


if __name__ == "__main__":
    main()
