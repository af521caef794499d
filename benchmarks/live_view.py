"""What the live view (`coopgrasp run --connect/--web/--view`) costs the control loop.

stable_grasp in pybullet, logged (writer process), run in pairs without and with the live
view (in alternating order) streaming to a headless Rerun client (a `rerun --serve-grpc` proxy
with a `rerun --save` client reading from it: no viewer drawing, which would itself take this
machine's cores).

    python benchmarks/live_view.py [duration_s] [repeats] [receiver_nice]

`receiver_nice` (default 0) runs the proxy and the client at that niceness: 19 stands for a
viewer on another computer (they then take only what the loop's machine leaves idle).

Prints, per variant, the median wall-clock µs per tick and the median of the loop's own work
per tick (the run's busy_ns column), the medians of the per-pair ratios, the share of one
core the live-view process used (its CPU time over the run's wall time), the rows it sent
(checked: at least 25 a simulated second) and the machine's load average.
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
from coopgrasp.replay.live import DISPLAY_HZ, LiveSink, LiveView, setup_for, share_history
from coopgrasp.replay.viewer import quiet_sdk_logs, rerun_executable

ROOT = Path(__file__).resolve().parents[1]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def once(
    registries, duration: float, log: Path, live_port: int | None
) -> tuple[float, float, float, int]:
    """(wall µs per tick, median loop work µs per tick, the live view's share of a core, rows
    it sent) of one logged run, with the live view streaming to `live_port` or without one."""
    loaded = load_experiment(
        ROOT / "experiments" / "stable_grasp.yaml", registries, [f"duration_s={duration}"]
    )
    runtime = build(loaded, registries)
    live = None
    if live_port is not None:  # as `coopgrasp run --connect PORT` does
        live = LiveView(LiveSink("connect", "stable_grasp", str(live_port)))
        share_history(runtime)
        live.start(setup_for(runtime, log), runtime.history)
        before = psutil.Process(live.pid).cpu_times()  # its start-up is not the run's
    result = run(runtime, log_path=log)
    cpu_s, rows = 0.0, 0
    if live is not None:
        problem = live.stop(runtime.history.count, result.events)
        assert problem is None, problem
        after = psutil.Process(live.pid).cpu_times()  # the live-view process's CPU
        cpu_s = after.user + after.system - before.user - before.system
        rows = live.rows_sent
        # what a 25 Hz view of the run holds: it must have streamed, not just started
        assert rows >= duration * DISPLAY_HZ, (rows, duration)
        live.close()
        runtime.history.release()
    h = runtime.history
    return (
        result.wall_s / result.ticks * 1e6,
        float(np.median(h.busy_ns[: h.count])) / 1e3,
        cpu_s / result.wall_s,
        rows,
    )


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    receiver_nice = int(sys.argv[3]) if len(sys.argv) > 3 else 0
    quiet_sdk_logs()
    registries = default_registries(plugins=False)
    port = _port()
    env = {**os.environ, "RERUN_APP_ONLY": "true"}
    nice = ["nice", "-n", str(receiver_nice)] if receiver_nice else []
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    server = subprocess.Popen(
        [*nice, rerun_executable(), "--serve-grpc", "--port", str(port)], **quiet
    )
    time.sleep(1.0)
    with tempfile.TemporaryDirectory() as tmp:
        client = subprocess.Popen(
            [
                *nice,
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
        load = [os.getloadavg()]
        try:
            plain, live = [], []
            for i in range(repeats):
                # the pair's order alternates: the second run of a pair also meets the first's
                # log being written back to disk
                for which in ("plain", "live") if i % 2 == 0 else ("live", "plain"):
                    if which == "plain":
                        plain.append(once(registries, duration, Path(tmp) / f"p{i}.mcap", None))
                    else:
                        live.append(once(registries, duration, Path(tmp) / f"l{i}.mcap", port))
        finally:
            for p in (client, server):
                p.terminate()
                p.wait()
        load.append(os.getloadavg())
    print(
        f"stable_grasp, pybullet, 1 kHz, logged, {duration:g} s simulated, {repeats} pairs, "
        f"receiver at nice {receiver_nice}:"
    )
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
    rows = statistics.median(b[3] for b in live)
    print(
        f"  the live-view process used {share:.1%} of one core during the runs (median) and "
        f"sent {rows:.0f} rows a run (median)"
    )
    print(
        f"  load average (1 min) {load[0][0]:.2f} at the start, {load[1][0]:.2f} at the end "
        f"({os.cpu_count()} CPUs, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})"
    )
    print("  pairs (wall us/tick without -> with):")
    for a, b in zip(plain, live, strict=True):
        print(f"    {a[0]:7.1f} -> {b[0]:7.1f}")


if __name__ == "__main__":
    main()
