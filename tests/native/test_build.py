"""The install without a C compiler: setup.py's build of the native extension fails, warns and
lets the install go on (the Python path runs then)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.conftest import ROOT

pytest.importorskip("setuptools")  # setup.py's build runs with the environment's setuptools


def test_a_failed_compile_only_warns(tmp_path) -> None:
    env = {**os.environ, "CC": "/bin/false", "LDSHARED": "/bin/false"}  # a compiler that fails
    ran = subprocess.run(
        [
            sys.executable,
            "setup.py",
            "-q",
            "build_ext",
            "--build-lib",
            str(tmp_path / "lib"),
            "--build-temp",
            str(tmp_path / "tmp"),
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
    )
    assert ran.returncode == 0, ran.stderr
    assert "native control path was not built" in ran.stderr
    assert not list((tmp_path / "lib").rglob("_core*"))
