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

import math
import os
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
    "one:1000:2000000:native",  # issue 28's target: 1 kHz, one emulator, 2 Mbaud
    "two:1000:2000000:native",  # the README's path, as shipped
    "one:1000:2000000:python",
    "one:1000:1000000:native",
]
KEYS = (
    "achieved_hz",
    "period_p50_ms",
    "jitter_p50_ms",
    "jitter_p99_ms",
    "jitter_max_ms",
    "skipped_pct",  # periods the wall clock skipped (missed, not made up)
)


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


def _children(pid: int) -> list[int]:
    out = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{tid}/children") as f:
            out += [int(c) for c in f.read().split()]
    return out


def one_run(tmp: Path, case: str, seconds: float) -> dict[str, float]:
    """One run of a case: timing statistics and, over the loop's steady part (from 0.5 s on),
    CPU per tick (us) of the loop, the writer and the emulators, and their waits for a CPU."""
    from coopgrasp.builtins import default_registries
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build
    from coopgrasp.pipeline.runner import run
    from coopgrasp.recording.reader import read_log

    boards, rate, baud, path = case.split(":")
    sets = [f"rate_hz={rate}"] + [f"robots.{r}.driver.baud={baud}" for r in ROBOTS]
    groups = [(r,) for r in ROBOTS] if boards == "two" else [ROBOTS]
    emus = [_emulator(tmp, g, sets) for g in groups]
    samples: list[tuple[int, float, dict[int, tuple[float, float]]]] = []
    emu_pids = [e.pid for e in emus]

    def sample(done: int, total: int) -> None:  # called by the loop in a tick's slack
        if done < total and done >= 0.5 * float(rate):
            pids = [os.getpid(), *_children(os.getpid())]  # the loop, its writer, the emulators
            samples.append((done, time.process_time(), {p: _schedstat(p) for p in pids}))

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
        result = run(runtime, log_path=log, progress=sample, progress_period_s=0.5)
        meta = read_log(log).metadata["coopgrasp.loop_timing"]
        if result.status != "completed":
            print(f"  {case}: {result.status}: {result.error}", file=sys.stderr)
        log.unlink()
    finally:
        for emu in emus:
            emu.terminate()
            emu.wait(timeout=20)
    (k0, cpu0, s0), (k1, cpu1, s1) = samples[0], samples[-1]
    us = 1e6 / (k1 - k0)

    def per_tick(pids: list[int], field: int) -> float:
        return sum(s1[p][field] - s0[p][field] for p in pids if p in s0 and p in s1) * us

    writer = [p for p in s1 if p not in emu_pids and p != os.getpid()]
    timing = {k: float(meta.get(k, "nan")) for k in KEYS}
    return timing | {
        "overruns": float(meta["overruns"]) / result.ticks,
        "in_a_row": float(meta["max_consecutive_overruns"]),
        "status_ok": float(result.status == "completed"),
        "loop_cpu_us": (cpu1 - cpu0) * us,  # the loop's process: control, I/O, recording calls
        "loop_wait_us": per_tick([os.getpid()], 1),
        "writer_cpu_us": per_tick(writer, 0) if writer else math.nan,
        "emu_cpu_us": per_tick(emu_pids, 0),
        "emu_wait_us": per_tick(emu_pids, 1),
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
        med = {
            k: statistics.median([r[k] for r in rows if not math.isnan(r[k])] or [math.nan])
            for k in rows[0]
        }
        loads = "/".join(f"{r['load']:.1f}" for r in rows)
        print(
            f"{case:>26}: {med['achieved_hz']:6.1f} Hz, period p50 {med['period_p50_ms']:.3f} ms, "
            f"jitter p50 {med['jitter_p50_ms']:.3f} / p99 {med['jitter_p99_ms']:.3f} / max "
            f"{med['jitter_max_ms']:.3f} ms, {med['skipped_pct']:.2f} % of periods skipped, "
            f"{med['overruns'] * 100:.1f} % overran (at most "
            f"{med['in_a_row']:.0f} in a row); CPU per tick: "
            f"loop {med['loop_cpu_us']:.0f} us, writer {med['writer_cpu_us']:.0f} us, "
            f"emulators {med['emu_cpu_us']:.0f} us; waits for a CPU per tick: loop "
            f"{med['loop_wait_us']:.0f} us, emulators {med['emu_wait_us']:.0f} us; "
            f"{sum(r['status_ok'] for r in rows):.0f}/{len(rows)} completed; "
            f"load {loads} (median of {runs} x {seconds:g} s)"
        )


if __name__ == "__main__":
    main()
