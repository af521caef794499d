"""us per call of FK, task Jacobian and warm-started IK for both paper robots (median of runs)."""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

from coopgrasp.config.load import load_robot_spec
from coopgrasp.robots.kinematics import Kinematics
from coopgrasp.robots.model import load_robot_model

ROOT = Path(__file__).resolve().parents[1]
CALLS = 2000
RUNS = 5


def timed(fn, args) -> float:
    runs = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        for a in args:
            fn(a)
        runs.append((time.perf_counter() - t0) / len(args) * 1e6)
    return statistics.median(runs)


def main() -> None:
    for name in ("planar_3r", "five_bar"):
        kin = Kinematics(
            load_robot_model(load_robot_spec(ROOT / "robots" / name / "robot.yaml").model)
        )
        q0 = kin.home_q[kin.act]
        rng = np.random.default_rng(0)
        qs = [q0 + rng.normal(scale=0.02, size=q0.size) for _ in range(CALLS)]
        R = kin.orientation_for(np.array([1.0, 0.0, 0.0])) if kin.rot_rows else None
        home = kin.fk(q0)
        # a target path like a control loop's: 0.1 mm steps around home, warm-started
        path = [
            home + 0.01 * np.array([np.sin(i / 300), np.cos(i / 450) - 1, 0]) for i in range(CALLS)
        ]
        iters: list[int] = []

        def ik(target, kin=kin, R=R, iters=iters):
            iters.append(kin.ik(target, R).iterations)

        fk_us = timed(kin.fk, qs)
        jac_us = timed(kin.jacobian, qs)
        ik_us = timed(ik, path)
        print(
            f"{name:>9}: FK {fk_us:6.1f} us, Jacobian {jac_us:6.1f} us, IK (warm start) "
            f"{ik_us:6.1f} us/solve, median {statistics.median(iters):.0f} iterations"
        )


if __name__ == "__main__":
    main()
