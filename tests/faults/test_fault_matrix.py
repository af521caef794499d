"""Every row of the fault matrix (tests/faults/matrix.py) through `coopgrasp run`: the exit
code, the supervisor's action and code (or the event / verdict) in the log."""

from __future__ import annotations

import pytest

from coopgrasp.recording.reader import read_log
from tests.conftest import ROOT
from tests.faults.matrix import ROWS, Row, block


def _id(r: Row) -> str:
    return f"{r.backend}-{r.fault}".replace(" ", "_")


def _check(cli, tmp_path, row: Row) -> None:
    log = tmp_path / "m.mcap"
    sets = [a for s in row.sets for a in ("--set", s)]
    path = ROOT / "experiments" / f"{row.experiment}.yaml"
    proc = cli("run", path, "-q", "-o", log, "--duration", str(row.duration_s), *sets)
    assert proc.returncode == row.exit, proc.stderr
    assert "Traceback" not in proc.stderr
    events = read_log(log).events
    actions = {
        (e.name.removeprefix("safety.").upper(), e.values.get("code", ""))
        for e in events
        if e.name.startswith("safety.")
    }
    names = {e.name for e in events}
    if row.action == "SAFE_STOP":  # the stop's own code is the first stop
        first = next(e for e in events if e.name == "safety.safe_stop")
        assert first.values["code"] == row.code, first.values
    elif row.action in ("HOLD", "CLAMP"):
        code, *more = row.code.split(", ")
        assert (row.action, code) in actions, actions
        assert "SAFE_STOP" not in {a for a, _ in actions}
        assert set(more) <= names
    elif row.code.startswith("never touched"):
        assert "never touched the object" in proc.stderr and "stuck at zero" in proc.stderr
    else:  # a verdict on the truth
        assert row.code in names and not [a for a in actions if a[0] == "SAFE_STOP"]


@pytest.mark.slow
@pytest.mark.parametrize("row", [r for r in ROWS if r.backend == "ideal"], ids=_id)
def test_ideal_rows(cli, tmp_path, row) -> None:
    _check(cli, tmp_path, row)


@pytest.mark.slow
@pytest.mark.parametrize("row", [r for r in ROWS if r.backend == "pybullet"], ids=_id)
def test_pybullet_rows(cli, tmp_path, row) -> None:
    _check(cli, tmp_path, row)


def test_the_doc_shows_the_tests_table() -> None:
    text = (ROOT / "docs" / "safety.md").read_text()
    assert block() in text, "docs/safety.md is stale: run python -m tests.faults.matrix"
