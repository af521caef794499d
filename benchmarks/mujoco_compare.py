"""pybullet and MuJoCo side by side on the paper's two experiments (the same files, `--backend`).

For each backend: stable_grasp (settling, recovery after the push, steady error, true against
measured force, slip, H) and transport (first contact, force-error RMS while carried, the
block's swing, slip) from full 40 s runs; then speed: whole ticks and the backend's own step +
readings (wrapped) in short stable_grasp runs alternated between the backends, medians.

    python benchmarks/mujoco_compare.py [timing_duration_s] [repeats]
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

from coopgrasp.analysis.metrics import compute_metrics
from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run

ROOT = Path(__file__).resolve().parents[1]
BACKENDS = ("pybullet", "mujoco")


def runtime(registries, name: str, backend: str, *overrides: str):
    path = ROOT / "experiments" / f"{name}.yaml"
    loaded = load_experiment(path, registries, ["recording.enabled=false", *overrides], backend)
    return build(loaded, registries)


def stable_grasp(registries, backend: str) -> dict[str, float]:
    rt = runtime(registries, "stable_grasp", backend)
    result = run(rt)
    h, n = rt.history, rt.history.count
    m = compute_metrics(h, result.events, rt.grasp_width_m)
    t = h.t_s[:n]
    hold = (t >= 15.0) & (t <= 23.5)
    band = [float(np.max(np.abs(h.force[:n][w] - 1.0))) for w in (hold, (t >= 28.0) & (t <= 38.0))]
    return {
        "status": result.status,
        "settling (s, slower robot)": max(f.settling_time_s or np.nan for f in m.forces),
        "recovery after push (s)": max((f.recovery_s or [np.nan])[0] or np.nan for f in m.forces),
        "steady error (N, max |mean|)": max(abs(f.steady_state_error_n) for f in m.forces),
        "max |F - 1 N| 15-23.5 s (N)": band[0],
        "max |F - 1 N| 28-38 s (N)": band[1],
        "measured F 15-23.5 s (N)": float(h.force[:n][hold].mean()),
        "true F 15-23.5 s (N)": float(h.force_true[:n][hold].mean()),
        "H max in hold (mm)": m.max_separation_in_hold_m * 1e3,
        "slip (mm)": m.slip_m * 1e3,
        "grasp held": m.grasp_held,
    }


def transport(registries, backend: str) -> dict[str, float]:
    rt = runtime(registries, "transport", backend)
    result = run(rt)
    h, n = rt.history, rt.history.count
    m = compute_metrics(h, result.events, rt.grasp_width_m)
    carried = h.t_s[:n] >= 15.0  # the sinusoid at full amplitude
    rms = np.sqrt(np.mean(h.error[:n][carried] ** 2, axis=0))
    x = h.object[:n][carried, 0]
    return {
        "status": result.status,
        "first contact (s, later robot)": max(f.first_contact_s or np.nan for f in m.forces),
        "force error RMS carried (N, max)": float(rms.max()),
        "block swing (mm, 15 commanded)": (x.max() - x.min()) / 2 * 1e3,
        "slip (mm)": m.slip_m * 1e3,
        "grasp held": m.grasp_held,
    }


def speed(registries, backend: str, duration: float) -> tuple[float, float]:
    """(us per whole tick, us per backend step + readings) of a stable_grasp run."""
    rt = runtime(registries, "stable_grasp", backend, f"duration_s={duration}")
    spent = [0]
    step = rt.backend.step

    def timed_step() -> None:
        t0 = time.perf_counter_ns()
        step()
        spent[0] += time.perf_counter_ns() - t0

    rt.backend.step = timed_step
    result = run(rt)
    return result.wall_s / result.ticks * 1e6, spent[0] / 1e3 / result.ticks


def table(title: str, rows: dict[str, dict[str, float]]) -> None:
    print(f"\n{title}")
    keys = list(rows[BACKENDS[0]])
    print(f"  {'':<34} {'pybullet':>10} {'mujoco':>10}")
    for k in keys:
        cells = []
        for b in BACKENDS:
            v = rows[b][k]
            cells.append(f"{v:>10.4g}" if isinstance(v, float) else f"{v!s:>10}")
        print(f"  {k:<34} {cells[0]} {cells[1]}")


def main() -> None:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    registries = default_registries(plugins=False)
    table("stable_grasp (40 s)", {b: stable_grasp(registries, b) for b in BACKENDS})
    table("transport (40 s)", {b: transport(registries, b) for b in BACKENDS})
    samples: dict[str, list[tuple[float, float]]] = {b: [] for b in BACKENDS}
    for _ in range(repeats):  # alternated: both backends see the same machine load
        for b in BACKENDS:
            samples[b].append(speed(registries, b, duration))
    tick = {b: statistics.median(s[0] for s in samples[b]) for b in BACKENDS}
    physics = {b: statistics.median(s[1] for s in samples[b]) for b in BACKENDS}
    print(f"\nspeed: stable_grasp, 1 kHz, {duration:g} s, no log, median of {repeats} alternated")
    print(f"  {'':<34} {'pybullet':>10} {'mujoco':>10} {'ratio':>7}")
    print(
        f"  {'us per tick (whole loop)':<34} {tick['pybullet']:>10.1f} {tick['mujoco']:>10.1f} "
        f"{tick['pybullet'] / tick['mujoco']:>6.2f}x"
    )
    print(
        f"  {'us per tick (step + readings)':<34} {physics['pybullet']:>10.1f} "
        f"{physics['mujoco']:>10.1f} {physics['pybullet'] / physics['mujoco']:>6.2f}x"
    )
    print(
        f"  {'real time factor':<34} {1e3 / tick['pybullet']:>9.1f}x {1e3 / tick['mujoco']:>9.1f}x"
    )


if __name__ == "__main__":
    main()
