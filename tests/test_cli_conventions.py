"""The CLI's conventions: a version from one place, shell completion offered."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from importlib.metadata import version
from pathlib import Path

import coopgrasp

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", "from coopgrasp.cli import main; main()", *args],
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_version_is_single_sourced() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert re.fullmatch(r"\d+\.\d+\.\d+([.-]?\w+)?", coopgrasp.__version__)
    assert version("coopgrasp") == coopgrasp.__version__  # what pip installed says the same


def test_version_option_prints_it() -> None:
    out = _cli("--version")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"coopgrasp {coopgrasp.__version__}"


def test_completion_is_offered() -> None:
    out = _cli("--help")
    assert out.returncode == 0, out.stderr
    assert "--install-completion" in out.stdout and "--show-completion" in out.stdout
