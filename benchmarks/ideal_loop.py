"""Real-time factor and us per tick of the ideal backend, with and without the log.

Both variants run in the same process, alternated, several times; medians are printed.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
from pathlib import Path

from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 5


def once(registries, log: Path | None, duration: float) -> tuple[float, float]:
    loaded = load_experiment(
        ROOT / "experiments" / "ideal_grasp.yaml", registries, [f"duration_s={duration}"]
    )
    result = run(build(loaded, registries), log_path=log)
    return result.wall_s / result.ticks * 1e6, result.real_time_factor


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    registries = default_registries(plugins=False)
    plain, logged = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(REPEATS):
            plain.append(once(registries, None, duration))
            logged.append(once(registries, Path(tmp) / f"{i}.mcap", duration))
    for name, rows in (("no log", plain), ("with log", logged)):
        us = statistics.median(r[0] for r in rows)
        rtf = statistics.median(r[1] for r in rows)
        print(
            f"ideal_grasp {name:>8}: {us:7.1f} us/tick, {rtf:6.1f}x real time (median of {REPEATS})"
        )
    ratios = [b[0] / a[0] for a, b in zip(plain, logged, strict=True)]
    print(f"recording cost: {statistics.median(ratios):.2f}x the tick time of an unrecorded run")


if __name__ == "__main__":
    main()
