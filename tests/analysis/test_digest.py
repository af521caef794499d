"""The digest (a ring History's end-of-run numbers, followed tick by tick) gives what the
arrays' functions give on the whole run: metrics, claims, friction-cone use, loop timing."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from coopgrasp.analysis.claims import check_claims
from coopgrasp.analysis.contacts import cone_usage
from coopgrasp.analysis.digest import Digest, Settling
from coopgrasp.analysis.metrics import compute_metrics, settling_time
from coopgrasp.analysis.summary import axis_of, new_digest, time_constant_of
from coopgrasp.config.load import load_experiment
from coopgrasp.core.history import History
from coopgrasp.core.records import EventRecord
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run

ROOT = Path(__file__).resolve().parents[2]


def _same(a, b, path: str = "") -> None:
    """Equal, NaN equal to NaN; the mean separation to 1e-15 (an exact sum, not numpy's)."""
    if dataclasses.is_dataclass(a):
        a, b = dataclasses.asdict(a), dataclasses.asdict(b)
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        if path.endswith("mean_separation_m"):
            assert b == pytest.approx(a, rel=1e-15, abs=0), path
        else:
            assert (a == b) or (math.isnan(a) and math.isnan(b)), f"{path}: {a!r} != {b!r}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def _compare(runtime, result, digest: Digest) -> None:
    h, events, exp = runtime.history, result.events, runtime.experiment
    axis = axis_of(exp)
    _same(compute_metrics(h, events, runtime.grasp_width_m, axis), digest.metrics())
    tau = time_constant_of(exp)
    claims = check_claims(
        exp.expect, h, events, runtime.grasp_width_m, exp.object.friction, tau=tau
    )
    _same(claims, digest.claims())
    _same(cone_usage(h, events, exp.object.friction), digest.cone_usage())
    for i in range(len(h.robot_names)):
        true = h.force_true[: h.count, i]
        peak = float(np.max(true)) if true.size and np.all(np.isfinite(true)) else 0.0
        assert digest.true_peak(i) == peak


def _run(registries, name: str, overrides: list[str]):
    loaded = load_experiment(ROOT / "experiments" / name, registries, overrides)
    runtime = build(loaded, registries)
    digest = new_digest(runtime)
    result = run(runtime, rows=digest.rows)
    return runtime, result, digest


def test_ideal_grasp_digest_equals_the_arrays(registries) -> None:
    runtime, result, digest = _run(registries, "ideal_grasp.yaml", [])
    assert digest.done == runtime.history.count == runtime.experiment.n_ticks
    _compare(runtime, result, digest)


@pytest.mark.parametrize("after", ["push_object.start", "withdraw_support"])
def test_a_safe_stop_and_a_withdrawal_are_followed(registries, after: str) -> None:
    """A withdrawal of the support, pushes (one at the withdrawal's time) and a safe stop
    mid-run: every cut the arrays make; recovery after a perturbation or after another event."""
    runtime, result, digest = _run(
        registries,
        "ideal_grasp.yaml",
        [
            "duration_s=8",
            "events=[{type: withdraw_support, t_s: 3.0}, "
            "{type: push_object, t_s: 3.0, force_n: [-0.3, 0, 0], duration_s: 0.2}, "
            "{type: push_object, t_s: 4.0, force_n: [-0.6, 0, 0], duration_s: 0.4}, "
            "{type: sensor_fault, robot: serial, fault: spike, t_s: 6.0, magnitude_n: 40}]",
            f"expect.recovery.after_event={after}",
        ],
    )
    assert result.status == "safe_stop"
    _compare(runtime, result, digest)


@pytest.mark.slow
def test_stable_grasp_digest_equals_the_arrays(registries) -> None:
    """pybullet: true contacts (the friction cone), object tilt, the shipped claims."""
    runtime, result, digest = _run(registries, "stable_grasp.yaml", [])
    _compare(runtime, result, digest)


def test_a_ring_run_gives_the_numbers_of_a_whole_one(registries) -> None:
    """The same run with a ring History (fed to the digest) and with a whole one."""
    loaded = load_experiment(ROOT / "experiments" / "ideal_grasp.yaml", registries, [])
    whole = build(loaded, registries)
    result = run(whole)
    ring = build(loaded, registries, ring=True)
    assert ring.history.ring and ring.history.rows < ring.experiment.n_ticks
    digest = new_digest(ring)
    ring_result = run(ring, rows=digest.rows)
    assert ring_result.ticks == result.ticks
    events = result.events
    axis = axis_of(whole.experiment)
    _same(compute_metrics(whole.history, events, whole.grasp_width_m, axis), digest.metrics())
    k = ring.history.count
    a = ring.history.first
    assert np.array_equal(ring.history.take(ring.history.force, a, k), whole.history.force[a:k])


def _history_of(t_ns: np.ndarray, force: np.ndarray, fref: float) -> History:
    n = len(t_ns)
    h = History(n, ["a"], [0], [0])
    for k in range(n):
        h.force_ref[k] = fref
        h.force_true[k] = force[k]
        h.record(k, int(t_ns[k]), force[k : k + 1], np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(3))
    return h


def test_settling_candidates_give_settling_time_for_any_band() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        n = int(rng.integers(1, 60))
        t = np.arange(n) * 0.01
        err = rng.normal(0, 1, n) * np.exp(-t * rng.uniform(0, 5))
        err[rng.random(n) < 0.1] = np.nan
        s = Settling()
        k = 0
        while k < n:  # blocks of any size
            m = int(rng.integers(1, 8))
            s.add(t[k : k + m], err[k : k + m])
            k += m
        for band in (0.0, 0.05, 0.3, 1.0, 5.0):
            assert s.time(band) == settling_time(t, err, band)


def test_blocks_of_any_size_give_the_same_numbers() -> None:
    """A synthetic run, fed in irregular blocks, against the arrays."""
    rng = np.random.default_rng(5)
    n = 700
    t_ns = np.arange(n) * 1_000_000
    force = 1.0 + 0.4 * np.exp(-np.arange(n) / 80.0) * np.sin(np.arange(n) / 7.0)
    force[:30] = 0.0
    force[400:420] = 0.01  # near zero for 20 ms: a loss with lost_for_s 0.01
    h = _history_of(t_ns, force, 1.0)
    events = [
        EventRecord(0.35, "push_object.start", 0, {}),
        EventRecord(0.6, "safety.safe_stop", 2, {}),
    ]
    d = Digest(["a"], None)
    k = 0
    while k < n:
        m = int(rng.integers(1, 50))
        seen = [e for e in events if e.t_s <= (k + m - 1) * 1e-3]
        d.rows(h, min(n, k + m), seen)
        k += m
    d.rows(h, n, events)
    _same(compute_metrics(h, events, None), d.metrics())


def test_loop_timing_of_a_wall_clock_ring() -> None:
    """A wall-clock run's timing statistics from a ring that has wrapped many times."""
    from coopgrasp.core.timing import loop_timing

    rng = np.random.default_rng(2)
    n, rows = 5000, 400
    wall = np.cumsum(rng.integers(900_000, 1_200_000, n))
    busy = rng.integers(100_000, 1_300_000, n)
    h = History(n, ["a"], rows=rows)
    d = Digest(["a"], None, rate_hz=1000.0, wall_clock=True)
    for k in range(n):
        r = h.slot(k)
        h.wall_ns[r] = wall[k]
        h.record(k, k * 1_000_000, np.ones(1), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(3))
        if (k + 1) % 100 == 0:
            d.rows(h, k + 1, [])  # as the loop: this tick's busy time comes after
        h.busy_ns[r] = busy[k]
    d.rows(h, n, [])
    assert d.loop_timing() == loop_timing(wall, busy, 1000.0)
