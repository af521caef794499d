"""The hardware loop against `coopgrasp emulate`: achieved rate and period jitter at 500 Hz and
1 kHz (stable_grasp_hw, log recorded; medians of runs), with the two boards in one emulator
process (one world) and in two (one each, as in the tests).

Usage: python benchmarks/hardware_loop.py [seconds per run] [runs]
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from coopgrasp.recording.reader import read_log

ROOT = Path(__file__).resolve().parents[1]
HW = ROOT / "experiments" / "stable_grasp_hw.yaml"
CLI = [sys.executable, "-m", "coopgrasp.cli"]
KEYS = ("achieved_hz", "period_p50_ms", "jitter_p50_ms", "jitter_p99_ms", "jitter_max_ms")


def _emulator(robots: dict[str, Path], rate: str) -> subprocess.Popen:
    emu = subprocess.Popen(
        [*CLI, "emulate", str(HW), "--set", rate]
        + [a for r, p in robots.items() for a in ("--robot", r, "--port", f"{r}={p}")],
        stdout=subprocess.PIPE,
        text=True,
    )
    while "ready" not in (emu.stdout.readline() or "ready"):
        pass
    return emu


def one_run(tmp: Path, rate_hz: int, seconds: float, split: bool) -> dict[str, float]:
    ports = {r: tmp / f"{r}.tty" for r in ("parallel", "serial")}
    rate = [f"rate_hz={rate_hz}"]
    groups = [{r: p} for r, p in ports.items()] if split else [ports]
    emus = [_emulator(g, rate[0]) for g in groups]
    try:
        log = tmp / f"run{rate_hz}.mcap"
        sets = [*rate, "safety.max_consecutive_overruns=1000000"]
        sets += [f"robots.{r}.driver.port={p}" for r, p in ports.items()]
        subprocess.run(
            [*CLI, "run", str(HW), "-q", "--out", str(log), "--duration", str(seconds)]
            + [a for s in sets for a in ("--set", s)],
            capture_output=True,
            text=True,
            timeout=seconds * 10 + 60,
        )
        meta = read_log(log).metadata["coopgrasp.loop_timing"]
        return {k: float(v) for k, v in meta.items()} | {
            "overruns": float(meta["overruns"]) / (seconds * rate_hz)
        }
    finally:
        for emu in emus:
            emu.terminate()
            emu.wait(timeout=20)


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
    runs = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    cases = [(rate, split) for split in (False, True) for rate in (500, 1000)]
    results: dict[tuple[int, bool], list[dict[str, float]]] = {c: [] for c in cases}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(runs):  # alternate the cases: the machine's noise hits all alike
            for rate, split in cases:
                results[rate, split].append(one_run(Path(tmp), rate, seconds, split))
                time.sleep(0.5)
    for (rate, split), rows in results.items():
        med = {k: statistics.median(r[k] for r in rows) for k in (*KEYS, "overruns")}
        where = "two emulator processes" if split else "one emulator process"
        print(
            f"{where:>22}, {rate:4d} Hz target: achieved {med['achieved_hz']:.1f} Hz, period p50 "
            f"{med['period_p50_ms']:.3f} ms, jitter p50 {med['jitter_p50_ms']:.3f} / p99 "
            f"{med['jitter_p99_ms']:.3f} / max {med['jitter_max_ms']:.3f} ms, "
            f"{med['overruns'] * 100:.1f} % ticks overran (median of {runs} x {seconds:g} s)"
        )


if __name__ == "__main__":
    main()
