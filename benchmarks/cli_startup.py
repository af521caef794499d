"""Wall time of `coopgrasp --help` (lazy imports keep it fast). Prints the median of N runs."""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

N = 9


def main() -> None:
    times = []
    for _ in range(N):
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "coopgrasp.cli", "--help"], check=True, capture_output=True
        )
        times.append(time.perf_counter() - t0)
    print(
        f"coopgrasp --help: median {statistics.median(times) * 1e3:.0f} ms "
        f"(min {min(times) * 1e3:.0f}, max {max(times) * 1e3:.0f}, n={N})"
    )


if __name__ == "__main__":
    main()
