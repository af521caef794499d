"""Plugin contracts, with a real installed third-party plugin (a dist-info on sys.path): a
product lacking a Protocol member is refused at its `type:` line, a plugin sensor's saturation
stops the run like the built-in one's, and a plugin backend gains an event by implementing that
event's capability alone."""

from __future__ import annotations

import textwrap

import pytest

from coopgrasp.recording.reader import read_log
from tests.conftest import run_cli
from tests.test_registry import _install_plugin

PLUGIN = '''
"""Third-party components: not coopgrasp code."""
from typing import Literal

import numpy as np

from coopgrasp.config.base import Config
from coopgrasp.core.commands import CommandKind
from coopgrasp.core.records import RobotReading


class HalfSensorConfig(Config):
    """Reads the true force, capped at its own full scale."""
    type: Literal["capped"]
    range_n: float = 3.0


class CappedSensor:
    def __init__(self, config, ctx):
        self.range_n = config.range_n

    def reset(self):
        pass

    def read(self, t_s, true_force_n):
        return min(true_force_n, self.range_n)


class NoResetSensorConfig(Config):
    """Lacks reset()."""
    type: Literal["no_reset"]


class NoResetSensor:
    range_n = 100.0

    def __init__(self, config, ctx):
        pass

    def read(self, t_s, true_force_n):
        return true_force_n


class WallConfig(Config):
    """A point finger against a spring wall (800 N/m) whose face a push moves."""
    type: Literal["wall"]


class WallBackend:
    command_kind = CommandKind.EE_POSITION

    def __init__(self, config, setup):
        self.dt = setup.dt_s
        self.reading = RobotReading.empty(0)
        self.start = np.asarray(setup.robots[0].initial_ee_m, float)
        self.wall = 0.0
        self.ticks = 0

    def reset(self):
        self.reading.ee_position_m[:] = self.start
        self.ticks = 0

    def read(self, index):
        return self.reading

    def command(self, index, cmd):
        self.reading.ee_position_m[:] = cmd

    def step(self):
        depth = self.reading.ee_position_m[0] - (self.wall - 0.025)  # its face, 25 mm before
        self.reading.force_true_n = max(0.0, 800.0 * depth)
        self.ticks += 1

    def object_position(self):
        return np.array([self.wall, 0.0, 0.0])

    def simulated_time_s(self):
        return self.ticks * self.dt

    def close(self):
        pass


class PushWallConfig(Config):
    """The same wall, and a push moves it: PushesObject by one method."""
    type: Literal["push_wall"]


class PushWallBackend(WallBackend):
    def add_object_force(self, force_n):
        self.wall += float(force_n[0]) / 800.0


def register(registries):
    registries.sensor.register(HalfSensorConfig, CappedSensor, origin="testplugin")
    registries.sensor.register(NoResetSensorConfig, NoResetSensor, origin="testplugin")
    registries.backend.register(WallConfig, WallBackend, origin="testplugin")
    registries.backend.register(PushWallConfig, PushWallBackend, origin="testplugin")
'''

EXPERIMENT = """
name: plugged
duration_s: {duration}
backend: {backend}
object: {{position_m: [0, 0, 0]}}
robots:
  finger:
    approach_axis: [1, 0, 0]
    sensor: {sensor}
    controller: {{type: optimal_admittance, force_ref_n: {f_r}, gamma: 0.05}}
    trajectory: {{type: waypoints, points: [{{t_s: 0, position_m: [-0.024, 0, 0]}}]}}
events: {events}
"""


def _run(tmp_path, log=None, *extra: str, **kw):
    env = _install_plugin(tmp_path, PLUGIN)
    values = {
        "duration": 2.0,
        "backend": "{type: ideal, object_fixed: true}",
        "sensor": "{type: ideal}",
        "f_r": 1.0,
        "events": "[]",
    }
    values.update(kw)
    exp = tmp_path / "plugged.yaml"
    exp.write_text(textwrap.dedent(EXPERIMENT.format(**values)))
    out = ["--no-log"] if log is None else ["--out", str(log)]
    return run_cli("run", exp, *out, "-q", *extra, env=env)


def test_a_plugin_lacking_a_method_is_refused_at_its_type_line(tmp_path) -> None:
    ran = _run(tmp_path, sensor="{type: no_reset}")
    assert ran.returncode == 2, ran.stderr
    assert "plugged.yaml:9:" in ran.stderr  # the sensor's line
    assert "robots.finger.sensor.type" in ran.stderr
    assert "plugin 'testplugin'" in ran.stderr and "lacks reset" in ran.stderr
    assert "Traceback" not in ran.stderr


def test_a_saturating_plugin_sensor_stops_the_run(tmp_path) -> None:
    # a full scale below the force limit is refused before the run: the supervisor could not
    # see a force over its limit
    refused = _run(tmp_path, sensor="{type: capped, range_n: 3.0}", f_r=5.0)
    assert refused.returncode == 2, refused.stderr
    assert (
        "calibrated full scale is 3 N" in refused.stderr and "max_force_n = 10 N" in refused.stderr
    )
    # with the limit at the full scale, F_r = 5 N is beyond the plugin sensor's 3 N: the
    # reading pins at its full scale and the supervisor stops the run
    sensor = "{type: capped, range_n: 3.0}"
    ran = _run(tmp_path, None, "--set", "safety.max_force_n=3.0", sensor=sensor, f_r=5.0)
    assert ran.returncode == 1, ran.stderr
    assert "force.saturated" in ran.stderr
    # the same experiment with a sensor whose range covers 5 N completes
    ok = _run(tmp_path, sensor="{type: capped, range_n: 20.0}", f_r=5.0)
    assert ok.returncode == 0, ok.stderr


def test_a_plugin_backend_gains_an_event_by_its_capability_alone(tmp_path) -> None:
    push = "[{type: push_object, t_s: 1.0, force_n: [0.4, 0, 0], duration_s: 0.5}]"
    refused = _run(tmp_path, backend="{type: wall}", events=push)
    assert refused.returncode == 2, refused.stderr
    assert "lacks the PushesObject capability" in refused.stderr
    assert "events[0].type" in refused.stderr
    log = tmp_path / "pushed.mcap"
    ran = _run(tmp_path, log=log, backend="{type: push_wall}", events=push)
    assert ran.returncode == 0, ran.stderr
    assert "plugged: completed" in ran.stderr
    names = [e.name for e in read_log(log).events]
    assert "push_object.start" in names and "push_object.end" in names
    # the push really went through the plugin's method: the wall moved 0.5 mm, then back
    obj = read_log(log).object[:, 0]
    assert obj.max() == pytest.approx(0.0005) and obj[-1] == pytest.approx(0.0)
