"""Where a whole `coopgrasp run` goes: a fresh interpreter per repeat, its wall time split into
imports, config, build, the writer's start and the first tick, the loop, finalisation (the log
closed) and the summary's numbers; beside it the CLI's whole process (`coopgrasp run ...`).

    python benchmarks/run_phases.py experiments/stable_grasp.yaml --backend mujoco --duration 0.01
    python benchmarks/run_phases.py experiments/stable_grasp.yaml --backend mujoco --no-log

Prints the median (min-max) of each phase over N repeats (default 5) and the load average. The
phases run the same functions as the CLI (`load_experiment`, `build(ring=True)`, the loop's
`run`, `run_metrics`, `run_claims`); "build" includes the engines' and Pinocchio's imports,
which happen there lazily.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from coopgrasp.analysis.summary import digest_for, run_claims, run_metrics
from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
t_imports = time.perf_counter()
path, backend, log = sys.argv[1], sys.argv[2] or None, sys.argv[4]
overrides = json.loads(sys.argv[3])
registries = default_registries()
loaded = load_experiment(path, registries, overrides, backend)
t_config = time.perf_counter()
runtime = build(loaded, registries, ring=True)
t_build = time.perf_counter()
first, flushed = [], []
def progress(done, total):
    if not first:
        first.append(time.perf_counter())
digest = digest_for(runtime)
def rows(*args):  # told of the ticks at every flush: the last one ends the loop
    if digest is not None:
        digest.rows(*args)
    flushed.append(time.perf_counter())
result = run(runtime, log_path=log or None, progress=progress, rows=rows)
t_end = time.perf_counter()
metrics = run_metrics(runtime, result, digest)
claims = run_claims(runtime, result, digest) if metrics is not None else []
t_summary = time.perf_counter()
loop_end = flushed[-1] if flushed else t_end
t_first = first[0] if first else loop_end
print(json.dumps({
    "imports": t_imports - t0, "config": t_config - t_imports, "build": t_build - t_config,
    "writer + 1st tick": t_first - t_build, "loop": loop_end - t_first,
    "finalisation": t_end - loop_end, "summary": t_summary - t_end,
    "status": result.status, "ticks": result.ticks,
}))
"""

PHASES = ["imports", "config", "build", "writer + 1st tick", "loop", "finalisation", "summary"]


def _child(exp: str, backend: str, overrides: list[str], log: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, exp, backend, json.dumps(overrides), log],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _whole(cli_args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", "run", *cli_args, "--quiet"],
        capture_output=True,
        cwd=ROOT,
    )
    return time.perf_counter() - t0


def _fmt(values: list[float]) -> str:
    return (
        f"{statistics.median(values) * 1e3:8.0f} ms "
        f"({min(values) * 1e3:.0f}-{max(values) * 1e3:.0f})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment")
    parser.add_argument("--backend", default="")
    parser.add_argument("--duration", type=float, default=None)
    parser.add_argument("--no-log", action="store_true")
    parser.add_argument("-n", type=int, default=5, help="repeats")
    args = parser.parse_args()
    overrides = [] if args.duration is None else [f"duration_s={args.duration}"]
    cli = [args.experiment]
    if args.backend:
        cli += ["--backend", args.backend]
    if args.duration is not None:
        cli += ["--duration", str(args.duration)]
    samples: dict[str, list[float]] = {p: [] for p in [*PHASES, "whole CLI process"]}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.n):
            log = "" if args.no_log else str(Path(tmp) / f"phases-{i}.mcap")
            doc = _child(args.experiment, args.backend, overrides, log)
            for p in PHASES:
                samples[p].append(doc[p])
            out = ["--no-log"] if args.no_log else ["--out", str(Path(tmp) / f"cli-{i}.mcap")]
            samples["whole CLI process"].append(_whole([*cli, *out]))
    load = os.getloadavg()
    what = " ".join(cli) + (" --no-log" if args.no_log else " (recorded)")
    print(f"{what}: {doc['status']}, {doc['ticks']} ticks, n={args.n}, load {load[0]:.2f}")
    for p, values in samples.items():
        print(f"  {p:<18} {_fmt(values)}")
    total = [sum(samples[p][i] for p in PHASES) for i in range(args.n)]
    print(f"  {'sum of phases':<18} {_fmt(total)}")


if __name__ == "__main__":
    main()
