"""Real-time factor of stable_grasp in pybullet at 1 kHz, with and without the log, and the
us per tick of each stage (measured by wrapping the stage methods of a separate run).

    python benchmarks/pybullet_rtf.py [duration_s] [repeats]

Prints medians; the with/without ratio comes from runs alternated in one process.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline import runner as runner_mod
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.registry import default_registries

ROOT = Path(__file__).resolve().parents[1]


def make(registries, duration: float):
    loaded = load_experiment(
        ROOT / "experiments" / "stable_grasp.yaml", registries, [f"duration_s={duration}"]
    )
    return build(loaded, registries)


def timed(totals: dict[str, float], name: str, fn):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter_ns()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[name] += time.perf_counter_ns() - t0

    return wrapper


def stages(registries, duration: float, log: Path) -> tuple[dict[str, float], float]:
    rt = make(registries, duration)
    totals: dict[str, float] = defaultdict(float)
    rt.backend.step = timed(totals, "physics (pybullet step + readings)", rt.backend.step)
    for ch in rt.channels:
        ch.sensor.read = timed(totals, "sensor model", ch.sensor.read)
        ch.controller.step = timed(totals, "admittance", ch.controller.step)
        ch.trajectory.position = timed(totals, "trajectory", ch.trajectory.position)
        ch.motion.command = timed(totals, "motion (IK + PID)", ch.motion.command)
    open_recorder = runner_mod.open_recorder

    def instrumented_recorder(runtime, path):
        rec = open_recorder(runtime, path)
        rec.flush = timed(totals, "recording (encode + write)", rec.flush)
        return rec

    runner_mod.open_recorder = instrumented_recorder
    try:
        result = run(rt, log_path=log)
    finally:
        runner_mod.open_recorder = open_recorder
    per_tick = {k: v / 1e3 / result.ticks for k, v in totals.items()}
    return per_tick, result.wall_s / result.ticks * 1e6


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    registries = default_registries(plugins=False)
    plain, logged = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            plain.append(run(make(registries, duration)).real_time_factor)
            logged.append(
                run(make(registries, duration), log_path=Path(tmp) / f"{i}.mcap").real_time_factor
            )
        split, total_us = stages(registries, duration, Path(tmp) / "stages.mcap")
    rtf_plain, rtf_log = statistics.median(plain), statistics.median(logged)
    print(f"stable_grasp, pybullet, 1 kHz, {duration:g} s simulated, median of {repeats}:")
    print(f"  without log: {rtf_plain:5.2f}x real time ({1e6 / (rtf_plain * 1000):6.1f} us/tick)")
    print(f"  with log:    {rtf_log:5.2f}x real time ({1e6 / (rtf_log * 1000):6.1f} us/tick)")
    print(f"  recording overhead: {rtf_plain / rtf_log - 1:+.0%} tick time")
    print(f"  per-stage us/tick (instrumented run, {total_us:.1f} us/tick in all):")
    for name, us in sorted(split.items(), key=lambda kv: -kv[1]):
        print(f"    {name:<36} {us:7.1f}")
    rest = total_us - sum(split.values())
    print(f"    {'loop, history, events (rest)':<36} {rest:7.1f}")


if __name__ == "__main__":
    main()
