"""Sweep throughput: runs per minute on 1 and 2 workers (ideal backend, 16 points of 20 s)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from coopgrasp.analysis.sweep import SweepConfig, run_sweep

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    sweep = SweepConfig(
        name="bench",
        base=ROOT / "experiments" / "ideal_grasp.yaml",
        overrides=["duration_s=20"],
        axes=[{"path": "object.stiffness_n_per_m", "values": [400 + 100 * i for i in range(16)]}],
    )
    rates = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rows = run_sweep(sweep, Path(tmp), workers=workers)
            rates[workers] = len(rows) / (time.perf_counter() - t0) * 60
        print(f"{workers} worker(s): {rates[workers]:.1f} runs/min")
    print(f"scaling 2 vs 1 workers: {rates[2] / rates[1]:.2f}x")


if __name__ == "__main__":
    main()
