"""Seconds to replay a 60 s stable_grasp log to .rrd (`coopgrasp replay LOG --save OUT.rrd`).

- Own work after imports: in a child interpreter that has imported rerun and the replay
  module and replayed the log once (lazy imports done), one more replay timed: reading the log
  (one pass: each chunk decompressed, its messages located from its message indices, the
  fixed-layout topics decoded as numpy arrays) and sending it into an .rrd (`send_columns`,
  one call per entity over every tick) until the file is flushed and closed. Wall clock and
  the process's CPU time (Rerun's encoder and file threads included): on a loaded machine
  the CPU time is what a quiet one takes.
- The whole command: `coopgrasp replay LOG --save OUT.rrd` in a fresh interpreter, wall
  clock and CPU time (user + system), imports and interpreter start included.

Medians of `repeats` runs. `--baseline TREE` times another checkout of the package the same
way, alternated run by run with this one (ratios from one run).

    python benchmarks/replay.py [repeats] [--log LOG.mcap] [--baseline TREE]
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

OWN_WORK = """
import json, sys, time
from pathlib import Path
import rerun
from coopgrasp.replay.rerun import open_stream, send, replay
log, out = Path(sys.argv[1]), Path(sys.argv[2])
replay(log, out)  # the first replay: lazy imports (yaml, mcap_ros2) land here
t0, c0 = time.perf_counter(), time.process_time()
rec, data = open_stream(log)
t1 = time.perf_counter()
rec.save(str(out))
send(rec, data, log)
rec.disconnect()  # flushes: the .rrd is complete on disk
t2, c2 = time.perf_counter(), time.process_time()
print(json.dumps({"read": t1 - t0, "send": t2 - t1, "wall": t2 - t0, "cpu": c2 - c0}))
"""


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


def _env(tree: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(tree)}


def own_work(tree: Path, log: Path, out: Path) -> dict[str, float]:
    """Read / send / whole seconds (wall) and CPU seconds of one replay, imports done."""
    res = subprocess.run(
        [sys.executable, "-c", OWN_WORK, str(log), str(out)],
        check=True,
        capture_output=True,
        text=True,
        env=_env(tree),
        cwd=tree,  # the interpreter puts its working folder first on the path
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def whole_command(tree: Path, log: Path, out: Path) -> tuple[float, float]:
    """(wall s, CPU s) of `coopgrasp replay LOG --save OUT` in a fresh interpreter."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", "replay", str(log), "--save", str(out)],
        check=True,
        capture_output=True,
        env=_env(tree),
        cwd=tree,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def _report(name: str, own: list[dict[str, float]], cmd: list[tuple[float, float]]) -> None:
    def med(key: str) -> float:
        return statistics.median(o[key] for o in own)

    print(
        f"  {name}: own work after imports {med('wall'):.3f} s wall (read {med('read'):.3f} "
        f"+ send {med('send'):.3f}), {med('cpu'):.3f} s CPU; whole command "
        f"{statistics.median(c[0] for c in cmd):.2f} s wall, "
        f"{statistics.median(c[1] for c in cmd):.2f} s CPU"
    )


def main() -> None:
    args = sys.argv[1:]
    options = {a: args[i + 1] for i, a in enumerate(args) if a in ("--log", "--baseline")}
    plain = [a for a in args if a not in options and a not in options.values()]
    repeats = int(plain[0]) if plain else 5
    trees = {"this tree": ROOT}
    if "--baseline" in options:
        trees["baseline"] = Path(options["--baseline"]).resolve()
    from coopgrasp.recording.tools import log_info

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        log = Path(options["--log"]) if "--log" in options else record(tmp / "stable60.mcap")
        log = log.resolve()
        info = log_info(log)
        own: dict[str, list[dict[str, float]]] = {k: [] for k in trees}
        cmd: dict[str, list[tuple[float, float]]] = {k: [] for k in trees}
        for i in range(repeats):
            for name, tree in trees.items():
                own[name].append(own_work(tree, log, tmp / f"own{i}.rrd"))
                cmd[name].append(whole_command(tree, log, tmp / f"cmd{i}.rrd"))
        print(
            f"replay of {log.name} ({info.duration_s:.0f} s, {info.messages:,} messages) to "
            f".rrd, medians of {repeats}; load average {os.getloadavg()[0]:.1f}:"
        )
        for name in trees:
            _report(name, own[name], cmd[name])
        if "baseline" in trees:
            for key in ("wall", "cpu"):
                ratio = statistics.median(
                    b[key] / a[key] for a, b in zip(own["this tree"], own["baseline"], strict=True)
                )
                print(f"  baseline / this tree, own work ({key}): {ratio:.1f}x")
            for k, key in enumerate(("wall", "cpu")):
                ratio = statistics.median(
                    b[k] / a[k] for a, b in zip(cmd["this tree"], cmd["baseline"], strict=True)
                )
                print(f"  baseline / this tree, whole command ({key}): {ratio:.1f}x")


if __name__ == "__main__":
    main()
