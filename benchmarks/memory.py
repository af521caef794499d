"""Peak memory of a recorded run against its length: the loop's process and the writer's.

Each case is `coopgrasp run EXPERIMENT --set duration_s=D -q` (the CLI's own command, with
its end-of-run metrics, claims and summary) in a fresh interpreter, which then reports its
own peak resident set (VmHWM in /proc/self/status: the loop's process) and that of the writer
process (its child: VmHWM read every 20 ms while it lives; getrusage's ru_maxrss would count
the loop's pages the child shared before its exec). The ratios compare a long run with a
short one of the same experiment, in the same invocation.

    python benchmarks/memory.py [--quick]
        (--quick: ideal_grasp 40 s and 200 s only; default: ideal_grasp 40 s against 600 s,
        pybullet stable_grasp 40 s against 240 s)
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _hwm_kib(pid: str = "self") -> int:
    """A process's peak resident set (KiB; 0 if it is gone)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0
    for line in text.splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return 0


def _watch_writer(peaks: dict[str, int], stop: threading.Event) -> None:
    """Keep the largest VmHWM seen of each writer process, a child of this one (once it runs
    the writer: between its fork and its exec a child shows this process's pages)."""
    while not stop.wait(0.02):
        for task in Path("/proc/self/task").iterdir():
            with contextlib.suppress(OSError):
                for pid in (task / "children").read_text().split():
                    cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
                    if b"coopgrasp.recording.process" in cmd:
                        peaks[pid] = max(peaks.get(pid, 0), _hwm_kib(pid))


def one(experiment: str, duration_s: float, out: str) -> None:
    """Run one case here (a fresh interpreter) and print its peaks as JSON."""
    import time

    from coopgrasp.cli import app

    peaks: dict[str, int] = {}
    stop = threading.Event()
    watcher = threading.Thread(target=_watch_writer, args=(peaks, stop), daemon=True)
    watcher.start()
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
    stop.set()
    watcher.join()
    writer = max(peaks.values(), default=0)
    print(json.dumps({"loop_kib": _hwm_kib(), "writer_kib": writer, "wall_s": wall}))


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
        [("ideal_grasp", 40.0, 600.0)]
        if quick
        else [
            ("ideal_grasp", 40.0, 600.0),
            ("stable_grasp", 40.0, 240.0),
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
