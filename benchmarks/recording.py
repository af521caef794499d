"""Recorder throughput (messages/s) and its overhead on the loop (the replay's own speed:
benchmarks/replay.py).

Overhead: recorded (writer process, writer thread) and unrecorded runs alternated in one
process, on pybullet stable_grasp and on the ideal backend (the cheapest loop, so the
recorder's share is the largest); the loop's work per tick comes from its own timing columns.
Medians of several runs.

    python benchmarks/recording.py [repeats] [--writer]   (--writer: the throughput only)
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.recording.tools import log_info

ROOT = Path(__file__).resolve().parents[1]


def _tick_us(runtime) -> float:
    """Mean work per tick of the loop (us), from the run's own timing columns."""
    h = runtime.history
    return float(h.busy_ns[: h.count].mean()) / 1e3


def overhead(registries, tmp: Path, experiment: str, seconds: float, repeats: int) -> None:
    """Unrecorded, writer-process and writer-thread runs alternated in one process."""
    loaded = {
        mode: load_experiment(
            ROOT / "experiments" / experiment,
            registries,
            [f"duration_s={seconds}", f"recording.writer={'process' if mode == 'none' else mode}"],
        )
        for mode in ("none", "process", "thread")
    }
    ticks: dict[str, list[float]] = {"none": [], "process": [], "thread": []}
    walls: dict[str, list[float]] = {k: [] for k in ticks}
    rates = []
    for i in range(repeats):
        for mode in ticks:
            runtime = build(loaded[mode], registries)
            log = None if mode == "none" else tmp / f"{experiment}-{mode}{i}.mcap"
            res = run(runtime, log_path=log)
            ticks[mode].append(_tick_us(runtime))
            walls[mode].append(res.wall_s)
            if mode == "process":
                rates.append(log_info(log).messages / res.wall_s)
    med = {k: statistics.median(v) for k, v in ticks.items()}
    for mode in ("process", "thread"):
        tick_ratio = statistics.median(
            b / a for a, b in zip(ticks["none"], ticks[mode], strict=True)
        )
        wall_ratio = statistics.median(
            b / a for a, b in zip(walls["none"], walls[mode], strict=True)
        )
        print(
            f"{experiment} {seconds:g} s, writer {mode}: loop work {med['none']:.1f} -> "
            f"{med[mode]:.1f} us/tick ({tick_ratio - 1:+.0%}); whole run incl. finishing the "
            f"log {wall_ratio - 1:+.0%}"
        )
    print(f"{experiment}: {statistics.median(rates):,.0f} messages/s written (writer process)")


def writer_throughput(registries, tmp: Path, experiment: str, seconds: float, repeats: int) -> None:
    """Messages per second of the writer's own work: a finished run's History written by the
    log core in this thread, flush by flush as the loop would hand it over (CPU time)."""
    from coopgrasp.pipeline.runner import open_recorder

    loaded = load_experiment(
        ROOT / "experiments" / experiment,
        registries,
        [f"duration_s={seconds}", "recording.writer=thread"],
    )
    runtime = build(loaded, registries)
    run(runtime)
    h = runtime.history
    flush = max(
        1, int(round(runtime.experiment.recording.flush_period_s * runtime.experiment.rate_hz))
    )
    rates = []
    for i in range(repeats):
        rt = build(loaded, registries)
        rt.history = h  # the finished run's rows
        recorder, _ = open_recorder(rt, tmp / f"writer-{experiment}-{i}.mcap")
        core = recorder.core  # its thread waits for jobs that never come: the core runs here
        t0 = time.thread_time()
        for upto in range(flush, h.count + 1, flush):
            core.write_rows(upto)
        core.write_rows(h.count)
        core.finish()
        cpu = time.thread_time() - t0
        rates.append(core.writer.messages / cpu)
        recorder.close(h.count)
        rt.backend.close()
    print(
        f"{experiment} {seconds:g} s: writer {statistics.median(rates):,.0f} messages/s of its "
        f"own CPU time (median of {repeats})"
    )


def main() -> None:
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    repeats = int(args[0]) if args else 3
    registries = default_registries(plugins=False)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        writer_throughput(registries, tmp, "ideal_grasp.yaml", 40.0, repeats)
        writer_throughput(registries, tmp, "stable_grasp.yaml", 40.0, repeats)
        if "--writer" in sys.argv:
            return
        overhead(registries, tmp, "stable_grasp.yaml", 10.0, repeats)
        overhead(registries, tmp, "ideal_grasp.yaml", 20.0, repeats)


if __name__ == "__main__":
    main()
