"""Cost of a pybullet tick of stable_grasp with a public robot (example-robot-data, URDF
unmodified) in the 3-DOF arm's place, against the shipped experiment: whole ticks, without the
log, runs alternated in one process so that the machine's load hits each alike.

    python benchmarks/wild_robots.py [duration_s] [repeats]

Prints the median microseconds per tick of each and its ratio to the shipped one.
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = {
    "shipped (planar 3R)": ROOT / "experiments" / "stable_grasp.yaml",
    "UR5 (6-DOF)": ROOT / "tests" / "data" / "wild" / "stable_grasp_ur5.yaml",
    "Panda (7-DOF + hand)": ROOT / "tests" / "data" / "wild" / "stable_grasp_panda.yaml",
    "FingerEdu (3-DOF)": ROOT / "tests" / "data" / "wild" / "stable_grasp_finger_edu.yaml",
}


def tick_us(registries, path: Path, duration: float) -> float:
    """Wall microseconds per tick of one run (no log)."""
    loaded = load_experiment(
        path, registries, [f"duration_s={duration}", "recording.enabled=false"]
    )
    runtime = build(loaded, registries)
    result = run(runtime, log_path=None)
    return result.wall_s / result.ticks * 1e6


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 6.0
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    registries = default_registries()
    times: dict[str, list[float]] = {k: [] for k in EXPERIMENTS}
    for _ in range(repeats):
        for name, path in EXPERIMENTS.items():
            times[name].append(tick_us(registries, path, duration))
    base = statistics.median(times["shipped (planar 3R)"])
    for name, values in times.items():
        med = statistics.median(values)
        print(f"{name:<24} {med:7.1f} us/tick  x{med / base:.2f}")


if __name__ == "__main__":
    main()
