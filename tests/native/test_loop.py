"""The loop on the native path equals the Python path: whole runs of the paper experiments and
the ideal grasp (force, offset, q_d and torque traces to 1e-9, the same events at the same
ticks), with native-tick counters so that a silent fallback cannot pass; the CLI's --no-native
and the log's record of which path ran."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from coopgrasp import native
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.recording.reader import read_log
from tests.conftest import ROOT

needs_native = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())


def _run(registries, name: str, use_native: bool, overrides=()):
    loaded = load_experiment(ROOT / "experiments" / f"{name}.yaml", registries, list(overrides))
    runtime = build(loaded, registries, native=use_native)
    return runtime, run(runtime)


def _assert_same(py, nat) -> None:
    (rp, res_p), (rn, res_n) = py, nat
    assert res_p.status == res_n.status == "completed"
    assert res_p.ticks == res_n.ticks == rp.history.capacity
    hp, hn, n = rp.history, rn.history, rp.history.count
    for field in ("force", "force_true", "x_r", "x_d", "x_c", "x", "error", "object"):
        diff = np.abs(getattr(hp, field)[:n] - getattr(hn, field)[:n]).max()
        assert diff <= 1e-9, (field, diff)
    for i in range(len(rp.channels)):
        for field in ("q_d", "tau", "q", "dq"):
            a, b = getattr(hp, field)[i][:n], getattr(hn, field)[i][:n]
            if a.size:
                assert np.abs(a - b).max() <= 1e-9, (field, i)
    ticks = [(round(e.t_s / rp.experiment.dt_s), e.name, e.values) for e in res_p.events]
    assert ticks == [(round(e.t_s / rn.experiment.dt_s), e.name, e.values) for e in res_n.events]


@needs_native
@pytest.mark.slow
@pytest.mark.parametrize("name", ["stable_grasp", "transport", "ideal_grasp"])
def test_whole_run_native_equals_python(registries, name: str) -> None:
    py = _run(registries, name, False)
    nat = _run(registries, name, True)
    assert py[0].control_path == "python" and nat[0].control_path == "native"
    assert all(ch.native is None for ch in py[0].channels)
    _assert_same(py, nat)
    n_ticks = nat[1].ticks
    for ch in nat[0].channels:  # the compiled path really ran (only a fault hands ticks back)
        assert ch.native.native_ticks == n_ticks, ch.native.handed_back
    assert len(py[1].events) >= 1  # the runs did something to compare (support, push)


@pytest.mark.slow
@needs_native
def test_short_runs_agree_and_count_native_ticks(registries) -> None:
    """The quick version of the above, for the quick suite."""
    for name, seconds in (("stable_grasp", 1.0), ("ideal_grasp", 3.0)):
        over = [f"duration_s={seconds}"]
        nat = _run(registries, name, True, over)
        _assert_same(_run(registries, name, False, over), nat)
        assert all(ch.native.native_ticks == nat[1].ticks for ch in nat[0].channels)


@needs_native
def test_a_plugin_component_keeps_its_robot_in_python(registries) -> None:
    """A robot with a component that is not the built-in class runs in Python; the other stays
    native ('mixed'), and the run still equals the all-Python one."""
    from coopgrasp.pipeline.build import native_dispatch
    from coopgrasp.sensors.ideal import IdealSensor

    class PluginSensor(IdealSensor):
        """A third-party sensor (the ideal one under another class)."""

    over = ["duration_s=2"]
    loaded = load_experiment(ROOT / "experiments" / "ideal_grasp.yaml", registries, over)
    runtime = build(loaded, registries)
    runtime.channels[1].sensor = PluginSensor(runtime.channels[1].sensor.config)
    native_dispatch(runtime)
    assert runtime.control_path == "mixed"
    assert runtime.channels[0].native is not None and runtime.channels[1].native is None
    mixed = (runtime, run(runtime))
    _assert_same(_run(registries, "ideal_grasp", False, over), mixed)
    assert runtime.channels[0].native.native_ticks == mixed[1].ticks


def _cli(tmp_path, *args: str, env=None):
    return subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", "run", *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, **(env or {})},
    )


@pytest.mark.slow
@needs_native
def test_cli_records_the_path_and_no_native_forces_python(tmp_path) -> None:
    exp = str(ROOT / "experiments" / "ideal_grasp.yaml")
    for flag, path in (([], "native"), (["--no-native"], "python")):
        log = tmp_path / f"{path}.mcap"
        ran = _cli(tmp_path, exp, "--duration", "3", "-q", "--out", str(log), *flag)
        assert ran.returncode == 0, ran.stderr
        meta = read_log(log).metadata["coopgrasp"]
        assert meta["control_path"] == path
        assert meta["native_build"] == (native.build_hash() if path == "native" else "")


def test_without_the_native_module_the_python_path_runs_and_says_so(tmp_path) -> None:
    log = tmp_path / "py.mcap"
    exp = str(ROOT / "experiments" / "ideal_grasp.yaml")
    ran = _cli(
        tmp_path,
        exp,
        "--duration",
        "3",
        "-q",
        "--out",
        str(log),
        env={"COOPGRASP_NO_NATIVE": "1"},
    )
    assert ran.returncode == 0, ran.stderr
    assert ran.stderr.count("running the Python control path") == 1
    assert read_log(log).metadata["coopgrasp"]["control_path"] == "python"
