"""pybullet and MuJoCo side by side on the paper's two experiments (the same files, `--backend`).

For each backend: stable_grasp (settling, recovery after the push, steady error, true against
measured force, slip, H) and transport (first contact, force-error RMS while carried, the
block's swing, slip) from full 40 s runs; then speed: whole ticks and the backend's own step +
readings (wrapped, in runs of their own) in short stable_grasp runs, medians.

    python benchmarks/mujoco_compare.py [timing_duration_s] [repeats] [--speed-only]

Speed: recorded (the writer process) and unrecorded runs on the native control path, both
backends alternated; wall and CPU time per tick (the loop thread's CPU, which other processes
on a shared machine do not inflate, and the writer's), real-time factors, the pybullet / MuJoCo
ratios, and the load average around the measurement.
"""

from __future__ import annotations

import os
import resource
import statistics
import sys
import tempfile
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


def runtime(registries, name: str, backend: str, *overrides: str, record: bool = False):
    path = ROOT / "experiments" / f"{name}.yaml"
    unrecorded = [] if record else ["recording.enabled=false"]
    loaded = load_experiment(path, registries, [*unrecorded, *overrides], backend)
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
        **{
            f"true F {lo:g}-{hi:g} s (N, {name})": float(h.force_true[:n][w, i].mean())
            for lo, hi in ((22.0, 24.0), (35.0, 40.0))
            for w in [(t >= lo) & (t <= hi)]
            for i, name in enumerate(h.robot_names)
        },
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


#: the speed table's columns: (label, backend, whole ticks in one compiled call where it can)
VARIANTS = [
    ("pybullet", "pybullet", True),
    ("mujoco", "mujoco", True),
    ("per tick", "mujoco", False),
]


def speed(
    registries, backend: str, duration: float, log: Path | None, spans: bool = True
) -> dict[str, float]:
    """One stable_grasp run on the native control path (when built), unwrapped: wall and CPU
    time per tick of the loop (its thread's CPU; a writer process's own CPU beside it).
    spans=False: the loop calls the robots and the backend tick by tick (pipeline/span.py)."""
    rt = runtime(registries, "stable_grasp", backend, f"duration_s={duration}", record=bool(log))
    rt.spans = spans
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu0 = time.thread_time_ns()
    result = run(rt, log_path=log)
    cpu = time.thread_time_ns() - cpu0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    writer = (after.ru_utime + after.ru_stime) - (children.ru_utime + children.ru_stime)
    assert result.status == "completed", result.error
    ticks = result.ticks
    return {
        "us/tick": result.wall_s / ticks * 1e6,
        "cpu us/tick": cpu / 1e3 / ticks,
        "writer cpu us/tick": writer / ticks * 1e6,
        "rtf": result.real_time_factor,
        "path": rt.control_path + (" + spans" if rt.span is not None and rt.span.ticks else ""),
    }


def physics(registries, backend: str, duration: float) -> float:
    """us per tick of the backend's own step + readings (its step wrapped, a separate run,
    tick by tick: a span steps MuJoCo from C)."""
    rt = runtime(registries, "stable_grasp", backend, f"duration_s={duration}")
    rt.spans = False
    spent = [0]
    step = rt.backend.step

    def timed_step() -> None:
        t0 = time.perf_counter_ns()
        step()
        spent[0] += time.perf_counter_ns() - t0

    rt.backend.step = timed_step
    result = run(rt)
    return spent[0] / 1e3 / result.ticks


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
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    duration = float(args[0]) if args else 10.0
    repeats = int(args[1]) if len(args) > 1 else 3
    registries = default_registries(plugins=False)
    if "--speed-only" not in sys.argv:
        table("stable_grasp (40 s)", {b: stable_grasp(registries, b) for b in BACKENDS})
        table("transport (40 s)", {b: transport(registries, b) for b in BACKENDS})
    speed_table(registries, duration, repeats)


def speed_table(registries, duration: float, repeats: int) -> None:
    """Recorded and unrecorded runs of pybullet, MuJoCo and MuJoCo tick by tick alternated
    `repeats` times (the same machine load for all), then the backends' step + readings;
    medians."""
    kinds = ("no log", "log")
    samples: dict[tuple[str, str], list[dict[str, float]]] = {
        (v[0], k): [] for v in VARIANTS for k in kinds
    }
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            for label, b, spans in VARIANTS:
                for k in kinds:
                    log = Path(tmp) / f"{b}-{r}.mcap" if k == "log" else None
                    samples[label, k].append(speed(registries, b, duration, log, spans))
                    if log is not None:
                        log.unlink()
    step = {
        b: statistics.median(physics(registries, b, duration) for _ in range(repeats))
        for b in BACKENDS
    }
    load1 = os.getloadavg()

    def med(v: str, k: str, key: str) -> float:
        return statistics.median(s[key] for s in samples[v, k])

    paths = " / ".join(samples[v[0], "no log"][0]["path"] for v in VARIANTS)
    print(
        f"\nspeed: stable_grasp, 1 kHz, {duration:g} s runs, medians of {repeats} alternated; "
        f"control path {paths}; load average (1 min) "
        f"{load0[0]:.2f} before, {load1[0]:.2f} after, on {os.cpu_count()} cores"
    )
    print(f"  {'':<36} {'pybullet':>9} {'mujoco':>9} {'per tick':>9} {'mj/pb':>6} {'spans':>6}")
    rows = [
        ("real time factor, no log", "no log", "rtf", "{:>8.1f}x"),
        ("real time factor, log written", "log", "rtf", "{:>8.1f}x"),
        ("us per tick, wall, no log", "no log", "us/tick", "{:>9.1f}"),
        ("us per tick, wall, log written", "log", "us/tick", "{:>9.1f}"),
        ("loop CPU us per tick, no log", "no log", "cpu us/tick", "{:>9.1f}"),
        ("loop CPU us per tick, log written", "log", "cpu us/tick", "{:>9.1f}"),
        ("writer process CPU us per tick", "log", "writer cpu us/tick", "{:>9.1f}"),
    ]
    for label, k, key, fmt in rows:
        a, b, c = (med(v[0], k, key) for v in VARIANTS)
        speedup = (lambda x, y: y / x) if key == "rtf" else (lambda x, y: x / y if y else 0.0)
        cells = " ".join(fmt.format(x) for x in (a, b, c))
        print(f"  {label:<36} {cells} {speedup(a, b):>5.2f}x {speedup(c, b):>5.2f}x")
    a, b = step["pybullet"], step["mujoco"]
    print(f"  {'us per tick, backend step + readings':<36} {a:>9.1f} {b:>9.1f}  (per-tick calls)")
    print(
        "  (mj/pb: MuJoCo against pybullet; spans: MuJoCo against MuJoCo tick by tick, in the "
        "same runs. CPU: the loop thread's own time, which other processes do not inflate; "
        "real time by loop CPU, no log: "
        f"{1e3 / med('mujoco', 'no log', 'cpu us/tick'):.0f}x MuJoCo, "
        f"{1e3 / med('per tick', 'no log', 'cpu us/tick'):.0f}x MuJoCo tick by tick, "
        f"{1e3 / med('pybullet', 'no log', 'cpu us/tick'):.0f}x pybullet)"
    )


if __name__ == "__main__":
    main()
