"""The emulator's fault grammar and its refusal of experiments it cannot emulate."""

from __future__ import annotations

import math
import subprocess

import pytest

from coopgrasp.emulate.faults import EmulatorFault, parse_fault
from tests.backends.hardware.conftest import CLI
from tests.conftest import ROOT


def test_fault_grammar() -> None:
    assert parse_fault("disconnect@12") == EmulatorFault("disconnect", None, 12.0)
    f = parse_fault("crc:serial@5+1.5%20")
    assert f == EmulatorFault("crc", "serial", 5.0, 1.5, 0.2)
    assert f.active(5.0) and f.active(6.4) and not f.active(6.5) and not f.active(4.9)
    assert parse_fault("stall@3").duration_s == math.inf
    for bad in ("explode@1", "crc", "crc@x", "drop@1+"):
        with pytest.raises(ValueError, match="KIND\\[:ROBOT\\]@START"):
            parse_fault(bad)


def test_a_simulated_experiment_is_refused_with_a_located_error() -> None:
    out = subprocess.run(
        [*CLI, "emulate", str(ROOT / "experiments" / "stable_grasp.yaml")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2, out.stderr
    assert "stable_grasp.yaml:" in out.stderr
    assert "backend.type: coopgrasp emulate takes a hardware experiment" in out.stderr


def test_a_bad_fault_is_a_usage_error() -> None:
    out = subprocess.run(
        [*CLI, "emulate", str(ROOT / "experiments" / "stable_grasp_hw.yaml"), "--fault", "x@1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2 and "bad fault 'x@1'" in out.stderr and "Traceback" not in out.stderr
