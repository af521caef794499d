"""µs per tick of stable_grasp in pybullet (unrecorded) at two git revisions, runs alternated.

    python benchmarks/compare_revisions.py OLD_REV [NEW_REV] [--runs 5] [--duration 8]
    python benchmarks/compare_revisions.py OLD_REV [NEW_REV] --instructions

Each revision is checked out into a temporary git worktree and run in its own process, so the
two never share an interpreter; the runs alternate (old, new, old, new, ...) so a machine whose
speed drifts affects both alike. Prints each pair and the median of the per-pair new/old ratios.
With --instructions it counts instructions instead (valgrind's cachegrind, the difference of a
1 s and a 3 s run over the 2000 ticks between them, so start-up cancels): a figure a busy
machine does not move.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# version-agnostic: default_registries moved from registry to builtins
SNIPPET = """
import sys, time
try:
    from coopgrasp.builtins import default_registries
except ImportError:
    from coopgrasp.registry import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
r = default_registries(plugins=False)
rt = build(load_experiment("experiments/stable_grasp.yaml", r, [f"duration_s={sys.argv[1]}"]), r)
res = run(rt)
print(res.wall_s / res.ticks * 1e6)
"""


def tick_us(tree: Path, duration: float) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run(
        [sys.executable, "-c", SNIPPET, str(duration)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return float(out.stdout.strip().splitlines()[-1])


def instructions_per_tick(tree: Path) -> float:
    """Instructions per tick of the loop (cachegrind; start-up cancels in the difference)."""
    counts = []
    for duration in (1.0, 3.0):
        env = {**os.environ, "PYTHONPATH": str(tree)}
        out = subprocess.run(
            ["valgrind", "--tool=cachegrind", "--cache-sim=no", "--cachegrind-out-file=/dev/null"]
            + [sys.executable, "-c", SNIPPET, str(duration)],
            cwd=tree,
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        line = next(x for x in out.stderr.splitlines() if "I" in x and "refs:" in x)
        counts.append(int(line.split("refs:")[1].strip().replace(",", "")))
    return (counts[1] - counts[0]) / 2000


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("old")
    ap.add_argument("new", nargs="?", default="HEAD")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--instructions", action="store_true", help="count instructions (valgrind)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        trees = {}
        for name, rev in (("old", args.old), ("new", args.new)):
            trees[name] = Path(tmp) / name
            subprocess.run(
                ["git", "worktree", "add", "--detach", str(trees[name]), rev],
                cwd=ROOT,
                check=True,
                capture_output=True,
            )
        try:
            if args.instructions:
                old, new = (instructions_per_tick(trees[n]) for n in ("old", "new"))
                print(
                    f"instructions per tick: old {old / 1e6:.3f} M, new {new / 1e6:.3f} M, "
                    f"new/old {new / old:.3f}"
                )
                return
            ratios = []
            for k in range(args.runs):
                old = tick_us(trees["old"], args.duration)
                new = tick_us(trees["new"], args.duration)
                ratios.append(new / old)
                print(
                    f"run {k + 1}: old {old:6.1f} us/tick, new {new:6.1f} us/tick, "
                    f"new/old {new / old:.3f}",
                    flush=True,
                )
            print(
                f"median new/old over {args.runs} alternated pairs: {statistics.median(ratios):.3f}"
            )
        finally:
            for tree in trees.values():
                subprocess.run(
                    ["git", "worktree", "remove", "--force", str(tree)],
                    cwd=ROOT,
                    capture_output=True,
                )


if __name__ == "__main__":
    main()
