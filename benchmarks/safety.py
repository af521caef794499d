"""us per tick of the safety supervisor (sense + offset + command + joint checks, one robot)."""

from __future__ import annotations

import statistics
import time

import numpy as np

from coopgrasp.config.schema import SafetyConfig
from coopgrasp.control.safety import Supervisor

TICKS = 20_000
RUNS = 5


def main() -> None:
    lim = SafetyConfig(workspace_min_m=(-1.0, -1.0, -1.0), workspace_max_m=(1.0, 1.0, 1.0))
    runs = []
    for _ in range(RUNS):
        x0 = np.array([0.0, 0.25, 0.1])
        sup = Supervisor([("r", lim, np.array([1.0, 0.0, 0.0]), 10.0, x0, None)])
        st = sup.state[0]
        st.lower, st.upper, st.velocity = np.full(3, -3.0), np.full(3, 3.0), np.full(3, 4.0)
        q, dq = np.zeros(3), np.zeros(3)
        positions = [x0.copy()]
        xc = x0.copy()
        t0 = time.perf_counter()
        for k in range(TICKS):
            t = k * 0.001
            if sup.sense(0, t, 1.0, 0.0, positions):
                sup.offset(0, t, 0.001, False)
            out = sup.command(0, t, xc, positions)
            sup.after_motion(0, t, True, q, dq, positions)
            xc = out
        runs.append((time.perf_counter() - t0) / TICKS * 1e6)
    median = statistics.median(runs)
    print(f"supervisor: {median:.1f} us per robot per tick (median of {RUNS} x {TICKS})")


if __name__ == "__main__":
    main()
