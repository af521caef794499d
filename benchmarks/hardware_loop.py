"""The hardware loop against `coopgrasp emulate`: achieved rate, period jitter and CPU per tick
(stable_grasp_hw, log recorded; medians of runs, the cases alternated so that the machine's
noise hits all alike).

A case is `BOARDS:RATE:BAUD:PATH`: BOARDS `one` (both boards in one emulator process, one world)
or `two` (one process each, as the README and the tests run them), RATE in Hz, BAUD the
emulated line, PATH `native` or `python` (the control path: `coopgrasp run --no-native`).

The loop runs in this process (as `coopgrasp run -q` runs it), so its CPU time per tick is
measured directly (`time.process_time`), beside the writer's (a child process) and the
emulators' (from /proc/PID/schedstat: time on a CPU, and time waiting for one). CPU time per
tick hardly moves with the machine's load; rates and jitter do, so the load average is printed.

Usage: python benchmarks/hardware_loop.py [seconds per run] [runs] [case ...]
  e.g. python benchmarks/hardware_loop.py 5 3 one:1000:2000000:native one:1000:2000000:python
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HW = ROOT / "experiments" / "stable_grasp_hw.yaml"
CLI = [sys.executable, "-m", "coopgrasp.cli"]
ROBOTS = ("parallel", "serial")
DEFAULT_CASES = [
    "two:500:1000000:native",  # the README's path, as shipped
    "two:500:1000000:python",
    "one:1000:2000000:native",  # issue 16's goal: 1 kHz, one emulator, 2 Mbaud
    "one:1000:2000000:python",
    "one:1000:1000000:native",
]
KEYS = ("achieved_hz", "period_p50_ms", "jitter_p50_ms", "jitter_p99_ms", "jitter_max_ms")


def _schedstat(pid: int) -> tuple[float, float]:
    """(s on a CPU, s waiting for one) of every thread of a process."""
    run = wait = 0.0
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/schedstat") as f:
                on, queued, _ = f.read().split()
        except (OSError, ValueError):
            continue
        run += int(on) * 1e-9
        wait += int(queued) * 1e-9
    return run, wait


def _emulator(tmp: Path, robots: tuple[str, ...], sets: list[str]) -> subprocess.Popen:
    args = [a for r in robots for a in ("--robot", r, "--port", f"{r}={tmp / r}.tty")]
    emu = subprocess.Popen(
        [*CLI, "emulate", str(HW), *args, *[a for s in sets for a in ("--set", s)]],
        stdout=subprocess.PIPE,
        text=True,
    )
    while "ready" not in (emu.stdout.readline() or "ready"):
        pass
    return emu


def one_run(tmp: Path, case: str, seconds: float) -> dict[str, float]:
    """One run of a case: timing statistics and CPU per tick (us) of each process."""
    from coopgrasp.builtins import default_registries
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build
    from coopgrasp.pipeline.runner import run
    from coopgrasp.recording.reader import read_log

    boards, rate, baud, path = case.split(":")
    sets = [f"rate_hz={rate}"] + [f"robots.{r}.driver.baud={baud}" for r in ROBOTS]
    groups = [(r,) for r in ROBOTS] if boards == "two" else [ROBOTS]
    emus = [_emulator(tmp, g, sets) for g in groups]
    try:
        registries = default_registries()
        overrides = [*sets, f"duration_s={seconds}", "safety.max_consecutive_overruns=1000000"]
        overrides += [f"robots.{r}.driver.port={tmp / r}.tty" for r in ROBOTS]
        runtime = build(
            load_experiment(HW, registries, overrides), registries, native=path == "native"
        )
        assert runtime.control_path == path, (runtime.control_path, path)
        log = tmp / "run.mcap"
        load = os.getloadavg()[0]
        emu0 = [_schedstat(e.pid) for e in emus]
        children0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu0, wall0 = time.process_time(), time.perf_counter()
        result = run(runtime, log_path=log)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        emu1 = [_schedstat(e.pid) for e in emus]
        ticks = result.ticks
        meta = read_log(log).metadata["coopgrasp.loop_timing"]
        log.unlink()
    finally:
        for emu in emus:
            emu.terminate()
            emu.wait(timeout=20)
    writer = (children.ru_utime + children.ru_stime) - (children0.ru_utime + children0.ru_stime)
    emu_cpu = sum(b[0] - a[0] for a, b in zip(emu0, emu1, strict=True))
    emu_wait = sum(b[1] - a[1] for a, b in zip(emu0, emu1, strict=True))
    us = 1e6 / ticks
    return {k: float(meta[k]) for k in KEYS} | {
        "overruns": float(meta["overruns"]) / ticks,
        "status_ok": float(result.status == "completed"),
        "loop_cpu_us": cpu * us,
        "writer_cpu_us": writer * us,
        # the boards tick at about this rate before and after the loop too (free-running)
        "emu_cpu_us": emu_cpu / (wall * float(meta["achieved_hz"])) * 1e6,
        "emu_wait_us": emu_wait / (wall * float(meta["achieved_hz"])) * 1e6,
        "load": load,
    }


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
    runs = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    cases = sys.argv[3:] or DEFAULT_CASES
    results: dict[str, list[dict[str, float]]] = {c: [] for c in cases}
    with tempfile.TemporaryDirectory(dir=ROOT / "logs") as tmp:
        for _ in range(runs):  # alternate the cases: the machine's noise hits all alike
            for case in cases:
                results[case].append(one_run(Path(tmp), case, seconds))
                time.sleep(0.5)
    for case, rows in results.items():
        med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
        loads = "/".join(f"{r['load']:.1f}" for r in rows)
        print(
            f"{case:>26}: {med['achieved_hz']:6.1f} Hz, period p50 {med['period_p50_ms']:.3f} ms, "
            f"jitter p50 {med['jitter_p50_ms']:.3f} / p99 {med['jitter_p99_ms']:.3f} / max "
            f"{med['jitter_max_ms']:.3f} ms, {med['overruns'] * 100:.1f} % late; CPU per tick: "
            f"loop {med['loop_cpu_us']:.0f} us, writer {med['writer_cpu_us']:.0f} us, "
            f"emulator {med['emu_cpu_us']:.0f} us (waited {med['emu_wait_us']:.0f} us for a "
            f"CPU); {sum(r['status_ok'] for r in rows):.0f}/{len(rows)} completed; "
            f"load {loads} (median of {runs} x {seconds:g} s)"
        )


if __name__ == "__main__":
    main()
