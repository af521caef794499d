"""Real-time factor and us per tick of the ideal backend, with and without the log.

The Python and native control paths, with and without the log, alternated in one process,
several times; medians are printed.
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


def once(registries, log: Path | None, duration: float, native: bool) -> tuple[float, float]:
    loaded = load_experiment(
        ROOT / "experiments" / "ideal_grasp.yaml", registries, [f"duration_s={duration}"]
    )
    result = run(build(loaded, registries, native=native), log_path=log)
    return result.wall_s / result.ticks * 1e6, result.real_time_factor


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    registries = default_registries(plugins=False)
    rows: dict[tuple[bool, bool], list[tuple[float, float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(REPEATS):
            for native in (False, True):
                rows.setdefault((native, False), []).append(
                    once(registries, None, duration, native)
                )
                log = Path(tmp) / f"{i}-{native}.mcap"
                rows.setdefault((native, True), []).append(once(registries, log, duration, native))
    for native in (False, True):
        path = "native" if native else "Python"
        for logged in (False, True):
            r = rows[native, logged]
            us = statistics.median(x[0] for x in r)
            rtf = statistics.median(x[1] for x in r)
            name = "with log" if logged else "no log"
            print(
                f"ideal_grasp {path:>6} {name:>8}: {us:7.1f} us/tick, {rtf:6.1f}x real time "
                f"(median of {REPEATS})"
            )
        ratios = [b[0] / a[0] for a, b in zip(rows[native, False], rows[native, True], strict=True)]
        print(f"  {path}: recording costs {statistics.median(ratios):.2f}x an unrecorded tick")


if __name__ == "__main__":
    main()
