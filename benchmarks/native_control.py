"""us per robot per tick of the control chain (sensor, trajectory, supervisor, admittance, IK,
PID, History row), native against Python, on the readings of a real stable_grasp run.

A Python run of stable_grasp records every tick's readings; both paths then replay them tick by
tick (the readings written into the backend's RobotReading before each call, untimed), so the
IK tracks the same moving targets as in the run. The native figure includes the call from Python
and the backend's `command`; the Python figure is the loop's per-robot step (pipeline/step.py),
timed the same way.
Medians of several passes, both paths alternated in one process.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

from coopgrasp import native
from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.pipeline.step import robot_step

ROOT = Path(__file__).resolve().parents[1]
PASSES = 5


def recorded_run(registries, duration: float):
    loaded = load_experiment(
        ROOT / "experiments" / "stable_grasp.yaml", registries, [f"duration_s={duration}"]
    )
    runtime = build(loaded, registries, native=False)
    run(runtime)
    return runtime.history


def fresh(registries, duration: float, use_native: bool):
    loaded = load_experiment(
        ROOT / "experiments" / "stable_grasp.yaml", registries, [f"duration_s={duration}"]
    )
    return build(loaded, registries, native=use_native)


def replay(runtime, rec, use_native: bool, noop: bool = False) -> tuple[list[float], float]:
    """(wall us per tick of each robot's control chain, thread CPU s of the whole replay) over
    the recorded readings; `noop`: the same replay with steps that do nothing (its CPU time is
    the feeding's, to subtract: CPU time is what a busy machine does not inflate)."""
    backend, sup, h = runtime.backend, runtime.supervisor, runtime.history
    channels, n = runtime.channels, len(runtime.channels)
    x_d, x_c = np.zeros((n, 3)), np.zeros((n, 3))
    dt = runtime.experiment.dt_s
    steps = []
    for i, ch in enumerate(channels):
        faults, toff = runtime.world.faults[ch.name], runtime.world.offsets[ch.name]
        step = robot_step(i, ch, backend, sup, faults, toff, h, x_d[i], x_c[i], dt)
        if use_native:
            step = ch.native.bind(i, step, backend, sup, faults, toff, h, x_d[i], x_c[i])
        steps.append(step)
    if noop:
        steps = [lambda k, t: 0.0] * n
    readings = [backend.read(i) for i in range(n)]
    perf = time.perf_counter_ns
    spent = [0] * n
    cpu0 = time.thread_time()
    for k in range(rec.count):
        t = k * dt
        for i in range(n):
            r = readings[i]
            r.q_rad[:] = rec.q[i][k]
            r.dq_rad_s[:] = rec.dq[i][k]
            r.tau_nm[:] = rec.tau[i][k]
            r.ee_position_m[:] = rec.x[k, i]
            r.force_true_n = float(rec.force_true[k, i])
            t0 = perf()
            steps[i](k, t)
            spent[i] += perf() - t0
    cpu = time.thread_time() - cpu0
    if use_native and not noop:
        for ch in channels:
            assert ch.native.python_ticks == 0, ch.native.handed_back
            ch.native.release()
    timer = min(-perf() + perf() for _ in range(1000))  # the timer's own cost, per call
    return [(s / rec.count - timer) / 1e3 for s in spent], cpu


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 6.0
    if not native.available():
        raise SystemExit(f"native path not available: {native.unavailable_reason()}")
    registries = default_registries(plugins=False)
    rec = recorded_run(registries, duration)
    rows: dict[bool, list[list[float]]] = {False: [], True: []}
    cpu: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(PASSES):
        feed = replay(fresh(registries, duration, False), rec, False, noop=True)[1]
        for use_native in (False, True):
            runtime = fresh(registries, duration, use_native)
            us, seconds = replay(runtime, rec, use_native)
            rows[use_native].append(us)
            cpu[use_native].append((seconds - feed) / rec.count / 2 * 1e6)
            runtime.backend.close()
    names = ["parallel (five-bar)", "serial (3R)"]
    for i, name in enumerate(names):
        py = statistics.median(r[i] for r in rows[False])
        nat = statistics.median(r[i] for r in rows[True])
        print(
            f"{name:>20}: Python {py:6.2f} us, native {nat:5.2f} us per tick (wall, including "
            f"the call), {py / nat:4.1f}x  (median of {PASSES}, {rec.count} ticks)"
        )
    py_cpu, nat_cpu = statistics.median(cpu[False]), statistics.median(cpu[True])
    print(
        f"{'both robots, CPU':>20}: Python {py_cpu:6.2f} us, native {nat_cpu:5.2f} us per robot "
        f"and tick (thread CPU time less the replay's own), {py_cpu / nat_cpu:4.1f}x"
    )


if __name__ == "__main__":
    main()
