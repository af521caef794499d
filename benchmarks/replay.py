"""Seconds to replay a 60 s stable_grasp log to .rrd (`coopgrasp replay LOG --save OUT.rrd`).

- Own work after imports, in this process (rerun, numpy and the reader imported beforehand):
  reading the log (one pass: each chunk decompressed, its messages located from its message
  indices, the fixed-layout topics decoded as numpy arrays), then sending it into an .rrd
  (`send_columns`, one call per entity over every tick) until the file is flushed and closed.
  Wall clock and this process's CPU time (Rerun's encoder and file threads included).
- The whole command: `coopgrasp replay LOG --save OUT.rrd` in a fresh interpreter, wall clock,
  imports and interpreter start included.

Medians of `repeats` runs, the two kinds alternated.

    python benchmarks/replay.py [repeats] [--log LOG.mcap]   (default: records a 60 s log)
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def record(path: Path, seconds: float = 60.0) -> Path:
    """A stable_grasp log of `seconds` in pybullet (the default writer)."""
    from coopgrasp.builtins import default_registries
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build
    from coopgrasp.pipeline.runner import run

    registries = default_registries(plugins=False)
    loaded = load_experiment(
        ROOT / "experiments/stable_grasp.yaml", registries, [f"duration_s={seconds}"]
    )
    run(build(loaded, registries), log_path=path)
    return path


def own_work(log: Path, out: Path) -> tuple[float, float, float, float]:
    """(read s, send s, whole s wall, whole s CPU) of one replay to `out`, imports done."""
    from coopgrasp.replay.rerun import open_stream, send

    t0, c0 = time.perf_counter(), time.process_time()
    rec, data = open_stream(log)
    t1 = time.perf_counter()
    rec.save(str(out))
    send(rec, data, log)
    rec.disconnect()  # flushes: the .rrd is complete on disk
    t2, c2 = time.perf_counter(), time.process_time()
    return t1 - t0, t2 - t1, t2 - t0, c2 - c0


def whole_command(log: Path, out: Path) -> float:
    """Wall seconds of `coopgrasp replay LOG --save OUT` in a fresh interpreter."""
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", "replay", str(log), "--save", str(out)],
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - t0


def main() -> None:
    args = sys.argv[1:]
    log_arg = Path(args[args.index("--log") + 1]) if "--log" in args else None
    plain = [a for i, a in enumerate(args) if not a.startswith("--") and args[i - 1] != "--log"]
    repeats = int(plain[0]) if plain else 5
    import rerun  # noqa: F401 - imported before timing: "own work after imports"

    from coopgrasp.recording.tools import log_info

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        log = log_arg or record(tmp / "stable60.mcap")
        info = log_info(log)
        own_work(log, tmp / "warm.rrd")  # first call: lazy imports (yaml, mcap_ros2) land here
        parts: list[tuple[float, float, float, float]] = []
        command: list[float] = []
        for i in range(repeats):
            parts.append(own_work(log, tmp / f"own{i}.rrd"))
            command.append(whole_command(log, tmp / f"cmd{i}.rrd"))
        read, sent, wall, cpu = (statistics.median(p[k] for p in parts) for k in range(4))
        print(
            f"replay of {log.name} ({info.duration_s:.0f} s, {info.messages:,} messages) to .rrd, "
            f"median of {repeats}:"
        )
        print(
            f"  own work after imports: {wall:.3f} s wall (read {read:.3f} + send {sent:.3f}), "
            f"{cpu:.3f} s CPU; min {min(p[2] for p in parts):.3f} s"
        )
        print(
            f"  whole command (fresh interpreter): {statistics.median(command):.2f} s "
            f"(min {min(command):.2f}, max {max(command):.2f})"
        )


if __name__ == "__main__":
    main()
