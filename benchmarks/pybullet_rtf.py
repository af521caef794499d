"""Real-time factor of stable_grasp in pybullet at 1 kHz, with and without the log, the us per
tick of each stage (measured by wrapping the stage methods of a separate run), and the physics
floor: the joint torques of a closed-loop run replayed open loop through the same backend (the
same calls in the same order, so pybullet reproduces the run exactly, checked), which is what a
tick costs with a control law that costs nothing.

    python benchmarks/pybullet_rtf.py [duration_s] [repeats]

Prints medians; the with/without ratio comes from runs alternated in one process.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline import runner as runner_mod
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run

ROOT = Path(__file__).resolve().parents[1]


def make(registries, duration: float, native: bool = False):
    """stable_grasp for `duration` s; Python control path unless `native`."""
    loaded = load_experiment(
        ROOT / "experiments" / "stable_grasp.yaml", registries, [f"duration_s={duration}"]
    )
    return build(loaded, registries, native=native)


def timed(totals: dict[str, float], name: str, fn):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter_ns()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[name] += time.perf_counter_ns() - t0

    return wrapper


def stages(registries, duration: float, log: Path) -> tuple[dict[str, float], float]:
    rt = make(registries, duration)
    totals: dict[str, float] = defaultdict(float)
    rt.backend.step = timed(totals, "physics (pybullet step + readings)", rt.backend.step)
    for ch in rt.channels:
        ch.sensor.read = timed(totals, "sensor model", ch.sensor.read)
        ch.controller.step = timed(totals, "admittance", ch.controller.step)
        ch.trajectory.position = timed(totals, "trajectory", ch.trajectory.position)
        ch.motion.command = timed(totals, "motion (IK + PID)", ch.motion.command)
    open_recorder = runner_mod.open_recorder

    def instrumented_recorder(runtime, path):
        rec, history = open_recorder(runtime, path)
        rec.flush = timed(totals, "recording (encode + write)", rec.flush)
        return rec, history

    runner_mod.open_recorder = instrumented_recorder
    try:
        result = run(rt, log_path=log)
    finally:
        runner_mod.open_recorder = open_recorder
    per_tick = {k: v / 1e3 / result.ticks for k, v in totals.items()}
    return per_tick, result.wall_s / result.ticks * 1e6


#: the backend methods events call: recorded in the closed-loop run, replayed at the same tick
_EVENT_METHODS = (
    "add_object_force",
    "withdraw_support",
    "set_object_stiffness",
    "set_object_friction",
    "displace_object",
)


def physics_floor(registries, duration: float) -> tuple[float, float, float]:
    """(us per tick of stepSimulation, us per tick of the whole replayed tick, max |dF| in N
    between the replay's true forces and the closed-loop run's)."""
    rt = make(registries, duration)
    calls: list[tuple[int, str, tuple]] = []
    backend = rt.backend
    for name in _EVENT_METHODS:
        method = getattr(backend, name)

        def record(*args, _name=name, _method=method):
            # the tick in progress is the number of steps the backend has taken (a declared
            # event acts before its tick's row is recorded, a triggered one after it)
            tick = round(backend.simulated_time_s() / rt.experiment.dt_s)
            calls.append((tick, _name, args))
            return _method(*args)

        setattr(backend, name, record)
    result = run(rt)
    h, n = rt.history, result.ticks
    torques = [h.tau[i][:n].copy() for i in range(len(rt.channels))]
    forces = h.force_true[:n].copy()

    replay = make(registries, duration).backend
    step_ns = [0]
    step_sim = replay._step_sim

    def timed_step() -> None:
        t0 = time.perf_counter_ns()
        step_sim()
        step_ns[0] += time.perf_counter_ns() - t0

    replay._step_sim = timed_step
    replay.reset()
    # tau[k + 1] is what the loop applied at tick k (the reading after the step logs it)
    pending = iter(calls)
    nxt = next(pending, None)
    worst = 0.0
    t0 = time.perf_counter_ns()
    for k in range(n - 1):
        for i, tau in enumerate(torques):
            replay.command(i, tau[k + 1])
        while nxt is not None and nxt[0] == k:
            getattr(replay, nxt[1])(*nxt[2])
            nxt = next(pending, None)
        replay.step()
        for i in range(len(torques)):
            worst = max(worst, abs(replay.read(i).force_true_n - forces[k + 1, i]))
    total_ns = time.perf_counter_ns() - t0
    replay.close()
    ticks = n - 1
    return step_ns[0] / 1e3 / ticks, total_ns / 1e3 / ticks, worst


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    registries = default_registries(plugins=False)
    rtf: dict[tuple[bool, bool], list[float]] = defaultdict(list)  # (native, logged)
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            for native in (False, True):
                rtf[native, False].append(run(make(registries, duration, native)).real_time_factor)
                log = Path(tmp) / f"{i}-{native}.mcap"
                rtf[native, True].append(
                    run(make(registries, duration, native), log_path=log).real_time_factor
                )
        split, total_us = stages(registries, duration, Path(tmp) / "stages.mcap")
    floors = [physics_floor(registries, duration) for _ in range(repeats)]
    print(f"stable_grasp, pybullet, 1 kHz, {duration:g} s simulated, median of {repeats}:")
    for native in (False, True):
        path = "native" if native else "Python"
        rtf_plain = statistics.median(rtf[native, False])
        rtf_log = statistics.median(rtf[native, True])
        print(f"  {path} control path:")
        print(f"    without log: {rtf_plain:5.2f}x real time ({1e3 / rtf_plain:6.1f} us/tick)")
        print(f"    with log:    {rtf_log:5.2f}x real time ({1e3 / rtf_log:6.1f} us/tick)")
        print(f"    recording overhead: {rtf_plain / rtf_log - 1:+.0%} tick time")
    print(f"  per-stage us/tick, Python path (instrumented run, {total_us:.1f} us/tick in all):")
    for name, us in sorted(split.items(), key=lambda kv: -kv[1]):
        print(f"    {name:<36} {us:7.1f}")
    rest = total_us - sum(split.values())
    print(f"    {'loop, history, events (rest)':<36} {rest:7.1f}")
    step_us = statistics.median(f[0] for f in floors)
    tick_us = statistics.median(f[1] for f in floors)
    worst = max(f[2] for f in floors)
    print("  physics floor (the run's torques replayed open loop, no control law):")
    print(f"    pybullet stepSimulation alone        {step_us:7.1f} us/tick")
    print(
        f"    + torques and readings               {tick_us:7.1f} us/tick "
        f"(caps the loop at {1e3 / tick_us:4.1f}x real time)"
    )
    print(f"    replay reproduces the run: max |F - F_run| = {worst:.3g} N")
    native_log = statistics.median(rtf[True, True])
    print(f"  native, recorded: {native_log * tick_us / 1e3:.2f} of the physics floor's speed")


if __name__ == "__main__":
    main()
