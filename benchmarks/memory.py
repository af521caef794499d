"""Peak memory of a recorded run against its length: the loop's process and the writer's.

Each case is `coopgrasp run EXPERIMENT --set duration_s=D -q` (the CLI's own command, with
its end-of-run metrics, claims and summary) in a fresh interpreter, which then reports its
own peak resident set (VmHWM in /proc/self/status: the loop's process) and that of its
children (getrusage(RUSAGE_CHILDREN).ru_maxrss: the writer process, the only child). The
ratios compare a long run with a short one of the same experiment, in the same invocation.

    python benchmarks/memory.py [--quick]
        (--quick: ideal_grasp 40 s and 200 s only; default: ideal_grasp 40 s against 600 s,
        pybullet stable_grasp 20 s against 120 s)
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _hwm_kib() -> int:
    """This process's peak resident set (KiB)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    raise RuntimeError("no VmHWM in /proc/self/status")


def one(experiment: str, duration_s: float, out: str) -> None:
    """Run one case here (a fresh interpreter) and print its peaks as JSON."""
    import time

    from coopgrasp.cli import app

    t0 = time.perf_counter()
    with contextlib.suppress(SystemExit):  # the CLI's exit code
        app(
            [
                "run",
                str(ROOT / "experiments" / f"{experiment}.yaml"),
                "--set",
                f"duration_s={duration_s}",
                "-q",
                "--out",
                out,
            ],
            standalone_mode=False,
        )
    wall = time.perf_counter() - t0
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB on Linux
    print(json.dumps({"loop_kib": _hwm_kib(), "writer_kib": children, "wall_s": wall}))


def case(experiment: str, duration_s: float) -> dict:
    """One case in a fresh interpreter: its peaks (KiB) and wall time (s)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "run.mcap")
        proc = subprocess.run(
            [sys.executable, __file__, "--one", experiment, str(duration_s), out],
            capture_output=True,
            text=True,
            check=False,
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode or not lines:
        raise RuntimeError(f"{experiment} {duration_s} s failed:\n{proc.stdout}\n{proc.stderr}")
    return json.loads(lines[-1])


def main(quick: bool) -> None:
    pairs = (
        [("ideal_grasp", 40.0, 200.0)]
        if quick
        else [
            ("ideal_grasp", 40.0, 600.0),
            ("stable_grasp", 20.0, 120.0),
        ]
    )
    print(f"{'experiment':14} {'s':>6} {'loop MB':>8} {'writer MB':>10} {'wall s':>7}")
    for name, short, long in pairs:
        got = {}
        for d in (short, long):
            got[d] = r = case(name, d)
            print(
                f"{name:14} {d:6.0f} {r['loop_kib'] / 1024:8.1f} {r['writer_kib'] / 1024:10.1f}"
                f" {r['wall_s']:7.1f}",
                flush=True,
            )
        a, b = got[short], got[long]
        print(
            f"{name:14} {long:.0f} s / {short:.0f} s: loop {b['loop_kib'] / a['loop_kib']:.2f}x,"
            f" writer {b['writer_kib'] / a['writer_kib']:.2f}x"
        )


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--one":
        one(sys.argv[2], float(sys.argv[3]), sys.argv[4])
    else:
        main("--quick" in sys.argv)
