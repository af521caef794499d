"""Sweep throughput: runs per minute on 1 and 2 workers (ideal: 16 x 20 s, pybullet: 4 x 5 s)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from coopgrasp.analysis.sweep import SweepConfig, run_sweep

ROOT = Path(__file__).resolve().parents[1]


def throughput(name: str, base: str, duration: float, points: int) -> None:
    sweep = SweepConfig(
        name="bench",
        base=ROOT / "experiments" / base,
        overrides=[f"duration_s={duration}"],
        axes=[
            {"path": "object.stiffness_n_per_m", "values": [400 + 50 * i for i in range(points)]}
        ],
    )
    rates = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rows = run_sweep(sweep, Path(tmp), workers=workers)
            rates[workers] = len(rows) / (time.perf_counter() - t0) * 60
        print(f"{name}, {workers} worker(s): {rates[workers]:.1f} runs/min")
    print(f"{name}: scaling 2 vs 1 workers {rates[2] / rates[1]:.2f}x")


def main() -> None:
    throughput("ideal 20 s", "ideal_grasp.yaml", 20.0, 16)
    throughput("pybullet 5 s", "stable_grasp.yaml", 5.0, 4)


if __name__ == "__main__":
    main()
