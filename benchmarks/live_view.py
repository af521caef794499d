"""What the live view (`coopgrasp run --connect/--web/--view`) costs the control loop.

stable_grasp in pybullet, logged (writer process), run alternately without and with the live
view streaming to a headless Rerun client (a `rerun --serve-grpc` proxy with a `rerun --save`
client reading from it: no viewer drawing, which would itself take this machine's cores).

    python benchmarks/live_view.py [duration_s] [repeats]

Prints, per variant, the median wall-clock µs per tick and the median of the loop's own work
per tick (the run's busy_ns column), the medians of the per-pair ratios, and the share of one
core the live-view process used (its CPU time over the run's wall time).
"""

from __future__ import annotations

import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.replay.live import LiveView, setup_for, share_history
from coopgrasp.replay.viewer import quiet_sdk_logs, rerun_executable

ROOT = Path(__file__).resolve().parents[1]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def once(
    registries, duration: float, log: Path, live_port: int | None
) -> tuple[float, float, float]:
    loaded = load_experiment(
        ROOT / "experiments" / "stable_grasp.yaml", registries, [f"duration_s={duration}"]
    )
    runtime = build(loaded, registries)
    live = None
    if live_port is not None:
        share_history(runtime)
        live = LiveView(setup_for(runtime, log, "--connect", str(live_port)))
        before = psutil.Process(live._proc.pid).cpu_times()  # its start-up is not the run's
    result = run(
        runtime,
        log_path=log,
        progress=(lambda d, t: live.attach(runtime.history)) if live else None,
    )
    cpu_s = 0.0
    if live is not None:
        problem = live.stop(runtime.history.count, result.events)
        assert problem is None, problem
        after = psutil.Process(live._proc.pid).cpu_times()  # the live-view process's CPU
        cpu_s = after.user + after.system - before.user - before.system
        live.close()
        runtime.history.release()
    h = runtime.history
    return (
        result.wall_s / result.ticks * 1e6,
        float(np.median(h.busy_ns[: h.count])) / 1e3,
        cpu_s / result.wall_s,
    )


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    quiet_sdk_logs()
    registries = default_registries(plugins=False)
    port = _port()
    env = {**os.environ, "RERUN_APP_ONLY": "true"}
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    server = subprocess.Popen([rerun_executable(), "--serve-grpc", "--port", str(port)], **quiet)
    time.sleep(1.0)
    with tempfile.TemporaryDirectory() as tmp:
        client = subprocess.Popen(
            [
                rerun_executable(),
                "--connect",
                f"rerun+http://127.0.0.1:{port}/proxy",
                "--save",
                str(Path(tmp) / "received.rrd"),
                "--port",
                str(_port()),
            ],
            **quiet,
        )
        try:
            plain, live = [], []
            for i in range(repeats):
                plain.append(once(registries, duration, Path(tmp) / f"p{i}.mcap", None))
                live.append(once(registries, duration, Path(tmp) / f"l{i}.mcap", port))
        finally:
            for p in (client, server):
                p.terminate()
                p.wait()
    print(f"stable_grasp, pybullet, 1 kHz, logged, {duration:g} s simulated, {repeats} pairs:")
    for name, rows in (("without live view", plain), ("with live view", live)):
        wall = statistics.median(r[0] for r in rows)
        busy = statistics.median(r[1] for r in rows)
        print(f"  {name:<18} {wall:7.1f} us/tick wall, {busy:7.1f} us/tick loop work")
    wall_ratio = statistics.median(b[0] / a[0] for a, b in zip(plain, live, strict=True))
    busy_ratio = statistics.median(b[1] / a[1] for a, b in zip(plain, live, strict=True))
    print(
        f"  live view: wall time per tick x{wall_ratio:.3f}, loop work per tick x{busy_ratio:.3f}"
    )
    share = statistics.median(b[2] for b in live)
    print(f"  the live-view process used {share:.1%} of one core during the runs (median)")
    print("  pairs (wall us/tick without -> with):")
    for a, b in zip(plain, live, strict=True):
        print(f"    {a[0]:7.1f} -> {b[0]:7.1f}")


if __name__ == "__main__":
    main()
