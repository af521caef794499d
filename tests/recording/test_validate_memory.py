"""`validate` builds the run as `run` does, with the History's ring: its memory does not grow
with the experiment's duration (it allocated the whole run's History: MemoryError at a day)."""

from __future__ import annotations

import tracemalloc

import pytest
from typer.testing import CliRunner

from coopgrasp.cli import app
from tests.conftest import ROOT


@pytest.mark.parametrize("duration_s", [4000, 86400])
def test_validate_memory_does_not_grow_with_duration(duration_s) -> None:
    tracemalloc.start()
    try:
        result = CliRunner().invoke(
            app,
            [
                "validate",
                str(ROOT / "experiments" / "ideal_grasp.yaml"),
                "--set",
                f"duration_s={duration_s}",
            ],
        )
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert result.exit_code == 0, result.output
    assert peak < 200 << 20, peak  # before: the whole run's History, 1.46 GB at 4000 s
