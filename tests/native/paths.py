"""One experiment on every control path: the Python reference (`--no-native`), the compiled
tick called tick by tick, and whole ticks in spans (where the backend has a native step), with
one comparison: the same status, the same events at the same ticks with the same values, the
same supervisor counts, and the same History (to 1e-9 between Python and C, to the bit between
the native tick and the span, which calls it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT
from tests.native.test_span import COLUMNS as SPAN_COLUMNS
from tests.native.test_span import PER_ROBOT

#: the History columns both paths write (test_span's list, less wall_ns: wall time differs)
COLUMNS = SPAN_COLUMNS[1:]
PATHS = ("python", "native", "spans")


def run_paths(
    registries: Any,
    experiment: str | Path,
    overrides: list[str] | tuple[str, ...] = (),
    backend: str | None = None,
    paths: tuple[str, ...] = PATHS,
) -> dict[str, tuple[Any, Any]]:
    """{path: (runtime, result)} of one experiment (a name under experiments/ or a file)."""
    path = (
        experiment if isinstance(experiment, Path) else ROOT / "experiments" / f"{experiment}.yaml"
    )
    out = {}
    for name in paths:
        loaded = load_experiment(path, registries, list(overrides), backend)
        runtime = build(loaded, registries, native=name != "python")
        runtime.spans = name == "spans"
        out[name] = (runtime, run(runtime))
    return out


def events(result: Any) -> list[tuple]:
    """A run's events as compared: time, name, level and every value."""
    return [(e.t_s, e.name, e.level, e.values) for e in result.events]


def safety_events(result: Any) -> list[tuple[float, str, str]]:
    """The supervisor's events: (t_s, action, code)."""
    return [
        (e.t_s, e.name, e.values["code"]) for e in result.events if e.name.startswith("safety.")
    ]


def assert_same_runs(runs: dict[str, tuple[Any, Any]], python_history: bool = True) -> None:
    """Every path ran the same run (see the module's docstring); the native paths really ran
    native (and the span path in spans, where it could). python_history=False: the History of
    the Python path is not compared with the native ones' (a run whose physics amplifies the
    1e-9 rounding difference; its events still must agree)."""
    rp, ref = runs["python"]
    assert rp.control_path == "python"
    for name, (rt, res) in runs.items():
        if name == "python":
            continue
        assert rt.control_path == "native", name
        for ch in rt.channels:  # native, and its compiled tick ran (or itself handed back:
            # a check of its own fired, as at tick 0 of a sensor broken from the start)
            nat = ch.native
            assert nat is not None and (nat.native_ticks or set(nat.handed_back) - {"stopped"})
        assert (res.status, res.error, res.ticks) == (ref.status, ref.error, ref.ticks), name
        assert events(res) == events(ref), name
        assert rt.supervisor.counts == rp.supervisor.counts, name
        assert rt.supervisor.stopped_at == rp.supervisor.stopped_at, name
        if python_history:
            _same_history(rp.history, rt.history, 1e-9, name)
    if "spans" in runs and "native" in runs:
        rs, rn = runs["spans"][0], runs["native"][0]
        assert rn.span is None
        _same_history(rn.history, rs.history, 0.0, "spans")


def _same_history(a: Any, b: Any, atol: float, what: str) -> None:
    assert a.count == b.count, what
    n = a.count
    for col in COLUMNS:
        x, y = getattr(a, col)[:n], getattr(b, col)[:n]
        if atol:
            np.testing.assert_allclose(y, x, rtol=0, atol=atol, err_msg=f"{what}: {col}")
        else:
            assert np.array_equal(x, y, equal_nan=True), f"{what}: {col}"
    for col in PER_ROBOT:
        for i, (x, y) in enumerate(zip(getattr(a, col), getattr(b, col), strict=True)):
            if atol:
                np.testing.assert_allclose(
                    y[:n], x[:n], rtol=0, atol=atol, err_msg=f"{what}: {col}[{i}]"
                )
            else:
                assert np.array_equal(x[:n], y[:n], equal_nan=True), f"{what}: {col}[{i}]"
