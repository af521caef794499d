"""Registries: registration rules, and a third-party plugin found through its entry point."""

from __future__ import annotations

import os
import textwrap
from typing import Literal

import pytest

from coopgrasp.config.base import Config
from coopgrasp.registry import Registry, RegistryError
from tests.conftest import ROOT, run_cli


class _A(Config):
    type: Literal["a"]


def test_registering_a_tag_twice_is_refused() -> None:
    reg = Registry("controller")
    reg.register(_A, lambda cfg, ctx: None)
    with pytest.raises(RegistryError, match="already registered"):
        reg.register(_A, lambda cfg, ctx: None, origin="other")


def test_lazy_factories_resolve_on_first_use() -> None:
    reg = Registry("controller")
    reg.register(_A, "copy:copy")
    assert reg.create(_A(type="a")) == _A(type="a")  # copy.copy(config), imported on first use
    reg2 = Registry("controller")
    reg2.register(_A, "no_such_module_xyz:thing")
    with pytest.raises(RegistryError, match="cannot load factory"):
        reg2.create(_A(type="a"))


PLUGIN = '''
"""A controller plugin: a constant push, not coopgrasp code."""
from typing import Literal
from coopgrasp.config.base import Config


class ConstantOffsetConfig(Config):
    """Pushes a fixed offset, whatever the force."""
    type: Literal["constant_offset"]
    offset_m: float


class ConstantOffset:
    force_ref_n = 0.0
    last_error_n = 0.0
    clamped = False

    def __init__(self, config, ctx):
        self.offset = config.offset_m

    def reset(self):
        pass

    def step(self, force_n, dt_s):
        return self.offset


def register(registries):
    registries.controller.register(ConstantOffsetConfig, ConstantOffset, origin="testplugin")
'''

EXPERIMENT = """
name: plugged
duration_s: 0.5
backend: {type: ideal, object_fixed: true}
object: {position_m: [0, 0, 0]}
robots:
  finger:
    approach_axis: [1, 0, 0]
    controller: {type: constant_offset, offset_m: 0.002}
    trajectory: {type: waypoints, points: [{t_s: 0, position_m: [-0.025, 0, 0]}]}
"""


def _install_plugin(tmp_path, body: str) -> dict[str, str]:
    """A real distribution on sys.path (a dist-info with entry_points.txt)."""
    (tmp_path / "cg_testplugin.py").write_text(body)
    dist = tmp_path / "cg_testplugin-0.1.dist-info"
    dist.mkdir(exist_ok=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: cg-testplugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[coopgrasp.plugins]\ntestplugin = cg_testplugin:register\n"
    )
    return {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{ROOT}"}


def test_entry_point_plugin_adds_a_controller_usable_from_yaml(tmp_path) -> None:
    env = _install_plugin(tmp_path, PLUGIN)
    exp = tmp_path / "plugged.yaml"
    exp.write_text(textwrap.dedent(EXPERIMENT))
    listed = run_cli("plugins", env=env)
    assert listed.returncode == 0, listed.stderr
    assert "constant_offset" in listed.stdout and "[testplugin]" in listed.stdout
    ran = run_cli("run", exp, "--no-log", "-q", env=env)
    assert ran.returncode == 0, ran.stderr
    assert "plugged: completed" in ran.stderr
    # the offset of 2 mm into a 800 N/m object gives 1.6 N: the plugin really drove the finger
    assert "1.600 (1.600) N" in ran.stderr


def test_a_broken_plugin_fails_loudly_naming_itself(tmp_path) -> None:
    env = _install_plugin(tmp_path, "def register(registries):\n    raise RuntimeError('boom')\n")
    proc = run_cli("plugins", env=env)
    assert proc.returncode == 2
    assert "plugin 'testplugin'" in proc.stderr and "boom" in proc.stderr
    assert "Traceback" not in proc.stderr
