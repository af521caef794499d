"""Real-time factor and us per tick of the ideal backend, with and without the log.

The Python path, the native path tick by tick and the native path in spans (whole ticks in one
compiled call: docs/native.md), with and without the log, alternated in one process, several
times; medians are printed.

    python benchmarks/ideal_loop.py [duration_s]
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


#: (label, native path, spans)
PATHS = [("Python", False, False), ("native, tick by tick", True, False), ("native", True, True)]


def once(
    registries, log: Path | None, duration: float, native: bool, spans: bool
) -> tuple[float, float]:
    loaded = load_experiment(
        ROOT / "experiments" / "ideal_grasp.yaml", registries, [f"duration_s={duration}"]
    )
    runtime = build(loaded, registries, native=native)
    runtime.spans = spans
    result = run(runtime, log_path=log)
    assert spans == (runtime.span is not None and runtime.span.ticks > 0)
    return result.wall_s / result.ticks * 1e6, result.real_time_factor


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    registries = default_registries(plugins=False)
    rows: dict[tuple[str, bool], list[tuple[float, float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(REPEATS):
            for path, native, spans in PATHS:
                for logged in (False, True):
                    log = Path(tmp) / f"{i}-{native}-{spans}.mcap" if logged else None
                    rows.setdefault((path, logged), []).append(
                        once(registries, log, duration, native, spans)
                    )
    for path, _, _ in PATHS:
        for logged in (False, True):
            r = rows[path, logged]
            us = statistics.median(x[0] for x in r)
            rtf = statistics.median(x[1] for x in r)
            name = "with log" if logged else "no log"
            print(
                f"ideal_grasp {path:>20} {name:>8}: {us:7.2f} us/tick, {rtf:7.1f}x real time "
                f"(median of {REPEATS})"
            )
        ratios = [b[0] / a[0] for a, b in zip(rows[path, False], rows[path, True], strict=True)]
        print(f"  {path}: recording costs {statistics.median(ratios):.2f}x an unrecorded tick")


if __name__ == "__main__":
    main()
