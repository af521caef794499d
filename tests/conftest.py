"""Shared fixtures: fresh registries per test, and writing small experiment files."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from coopgrasp.builtins import default_registries
from coopgrasp.registry import Registries

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def registries() -> Registries:
    """A fresh set of registries (built-ins only, no entry-point plugins)."""
    return default_registries(plugins=False)


@pytest.fixture
def write(tmp_path: Path):
    """write('name.yaml', text) -> path of a dedented file in tmp_path."""

    def _write(name: str, text: str) -> Path:
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text).lstrip("\n"))
        return path

    return _write


def logged_run(experiment: str, log: Path, *overrides: str) -> Path:
    """Run experiments/<experiment> in process with `--set`-style overrides, its log written
    to `log` (asserted completed); returns the log's path."""
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build
    from coopgrasp.pipeline.runner import run

    registries = default_registries(plugins=False)
    loaded = load_experiment(ROOT / "experiments" / experiment, registries, list(overrides))
    assert run(build(loaded, registries), log_path=log).status == "completed"
    return log


PUSH_PULL = """
name: closed_form
duration_s: {duration}
backend: {{type: ideal, object_fixed: true}}
object:
  position_m: [0.0, 0.0, 0.0]
  stiffness_n_per_m: {k_o}
  damping_n_s_per_m: 0.0
robots:
  finger:
    approach_axis: [1, 0, 0]
    controller: {{type: optimal_admittance, force_ref_n: {f_r}, gamma: {gamma}, alpha: {alpha}}}
    trajectory: {{type: waypoints, points: [{{t_s: 0, position_m: [{x0}, 0, 0]}}]}}
recording: {{enabled: false}}
"""


def run_cli(
    *args: str, env: dict[str, str] | None = None, cwd: Path | None = None, timeout: float = 600
):
    """`coopgrasp ARGS...` in a subprocess, as a user runs it: CompletedProcess with text output.

    The timeout only guards against a hang; it is never a time bound of the test."""
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=timeout,
    )


@pytest.fixture
def cli():
    """cli('run', path, '-q', ...) -> CompletedProcess of `coopgrasp ...` (see run_cli)."""
    return run_cli


#: the one line the CLI adds where the native path is unavailable (CI's COOPGRASP_NO_NATIVE run)
PYTHON_PATH_NOTICE = "coopgrasp: running the Python control path"


def error_lines(stderr: str) -> list[str]:
    """The non-empty lines of a CLI's stderr, without the Python-path notice."""
    return [
        ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith(PYTHON_PATH_NOTICE)
    ]
