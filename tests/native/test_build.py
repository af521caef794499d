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


def test_a_stale_build_is_refused(monkeypatch) -> None:
    """C sources edited after the build: the extension is not used, and the reason says how to
    rebuild."""
    from coopgrasp import native

    if not native.available():
        pytest.skip(native.unavailable_reason())
    monkeypatch.setattr(native, "_state", {})
    monkeypatch.setattr(native, "source_hash", lambda: "0" * 16)
    assert not native.available()
    assert (
        "stale" in native.unavailable_reason() and "pip install -e ." in native.unavailable_reason()
    )
    assert native.build_hash() == ""
