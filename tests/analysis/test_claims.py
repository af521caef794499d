"""Declared claims (`expect:`): judged at the end of `coopgrasp run` and by `coopgrasp report`,
an unmet one named with exit 1; the one grasp-lost judgement (analysis/grasp.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from coopgrasp.analysis.claims import check_claims, failed
from coopgrasp.analysis.grasp import grasp_loss
from coopgrasp.config.claims import ExpectConfig, GraspHeldClaim
from coopgrasp.core.history import History
from coopgrasp.core.records import EventRecord
from tests.conftest import ROOT

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")


def _held_history(n: int = 2000, dt: float = 0.001) -> History:
    """Two fingers at 1 N from t = 0.1 s, the object still: a grasp that holds."""
    h = History(n, ["a", "b"])
    for k in range(n):
        touching = k >= 100
        f = np.array([1.0, 1.0]) if touching else np.zeros(2)
        h.force_true[k] = f
        h.force_ref[k] = 1.0
        h.record(k, int(k * dt * 1e9), f, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(3))
    return h


def test_a_held_grasp_is_not_lost() -> None:
    assert grasp_loss(_held_history(), []) is None


def test_true_force_near_zero_for_the_set_time_is_a_loss() -> None:
    h = _held_history()
    h.force_true[1000:1150, 1] = 0.0  # 150 ms: shorter than 0.2 s, still held
    assert grasp_loss(h, []) is None
    h.force_true[1000:1300, 1] = 0.0  # 300 ms: lost when it began
    loss = grasp_loss(h, [])
    assert loss is not None and loss.t_s == pytest.approx(1.0) and "b's true force" in loss.reason
    assert grasp_loss(h, [], GraspHeldClaim(lost_for_s=0.5)) is None  # a longer allowance


def test_a_drop_along_gravity_is_a_loss() -> None:
    h = _held_history()
    h.object[1500:, 2] = -0.006  # 6 mm down
    loss = grasp_loss(h, [])
    assert loss is not None and loss.t_s == pytest.approx(1.5) and "dropped 6.0 mm" in loss.reason
    assert grasp_loss(h, [], GraspHeldClaim(max_drop_m=0.01)) is None


def test_the_grasp_lost_event_decides_when_present() -> None:
    events = [EventRecord(0.7, "grasp.lost", 2, {"message": "slip"})]
    loss = grasp_loss(_held_history(), events)
    assert loss is not None and loss.t_s == 0.7 and "grasp.lost" in loss.reason


def test_no_first_contact_never_held() -> None:
    h = _held_history()
    h.force[:, 1] = 0.0
    loss = grasp_loss(h, [])
    assert loss is not None and "never all touched" in loss.reason


def test_each_claim_passes_or_fails_with_its_figure() -> None:
    h = _held_history()
    expect = ExpectConfig.model_validate(
        {
            "grasp_held": True,
            "settling": {"within_s": 0.5},
            "peak_force": {"max_n": 0.9},
            "force_error_rms": [{"window_s": [0.5, 1.5], "max_n": 0.01}],
            "true_force": {"windows_s": [[0.5, 1.0]], "tolerance_fraction": 0.03},
            "recovery": {"within_s": 1.0},
        }
    )
    results = {c.name: c for c in check_claims(expect, h, [], None)}
    assert results["grasp_held"].passed
    assert results["settling"].passed and results["settling"].value == pytest.approx(0.1)
    assert not results["peak_force"].passed and "1.00 N" in results["peak_force"].figure
    assert results["force_error_rms[0]"].passed and results["force_error_rms[0]"].value == 0.0
    assert results["true_force"].passed
    # the event it follows never happened: not judged (neither met nor failed)
    assert results["recovery"].passed is None
    assert "no push_object.start" in results["recovery"].figure
    assert [c.name for c in failed(list(results.values()))] == ["peak_force"]


def test_a_biased_true_force_fails_the_true_force_claim() -> None:
    h = _held_history()
    h.force_true[:, 0] *= 0.86  # the uncalibrated sensor's bias (issue 18)
    expect = ExpectConfig.model_validate({"true_force": {"windows_s": [[0.5, 1.5]]}})
    (c,) = check_claims(expect, h, [], None)
    assert not c.passed and "-14.0 %" in c.figure and c.value == pytest.approx(0.14)


def test_friction_margin_needs_the_contacts_and_judges_them() -> None:
    h = _held_history()
    expect = ExpectConfig.model_validate({"friction_margin": {"min_margin": 0.1}})
    (c,) = check_claims(expect, h, [], None, friction=0.5)
    assert not c.passed and "no contact forces" in c.figure  # the History has none
    h.contact_normal[: h.count] = 1.0
    h.contact_tangential[: h.count] = 0.3  # 60 % of the cone (mu = 0.5)
    (c,) = check_claims(expect, h, [], None, friction=0.5)
    assert c.passed and c.value == pytest.approx(0.4)
    h.contact_tangential[1200, 1] = 0.475  # 95 % of the cone at one tick
    (c,) = check_claims(expect, h, [], None, friction=0.5)
    assert not c.passed and c.value == pytest.approx(0.05)


def test_a_typo_in_expect_is_a_located_error(cli, write) -> None:
    path = write("bad.yaml", Path(IDEAL).read_text())
    text = path.read_text().replace("  grasp_held: {}", "  grasp_hold: {}")
    path.write_text(text)
    out = cli("validate", str(path))
    assert out.returncode == 2
    assert "expect.grasp_hold" in out.stderr and "bad.yaml:" in out.stderr


@pytest.mark.slow
def test_a_lost_grasp_fails_the_run_naming_the_claim(cli, tmp_path) -> None:
    """The object pulled out of the ideal grasp: exit 1, naming grasp_held, in run and report."""
    log = tmp_path / "lost.mcap"
    out = cli(
        "run",
        IDEAL,
        "-q",
        "--out",
        str(log),
        "--set",
        "duration_s=8",
        "--set",
        "events=[{type: contact_loss, t_s: 6.0}]",
        "--set",
        "expect={grasp_held: true, peak_force: {max_n: 5.0}}",
    )
    assert out.returncode == 1, out.stderr
    assert "FAIL grasp_held" in out.stderr and "lost at 6.00" in out.stderr
    assert "does not meet its claims" in out.stderr and "grasp_held (" in out.stderr
    assert "peak_force (" not in out.stderr.split("does not meet")[1]  # only the unmet one
    rep = cli("report", str(log), "--out", str(tmp_path / "rep"))
    assert rep.returncode == 1 and "grasp_held" in rep.stderr
    claims = json.loads((tmp_path / "rep" / "claims.json").read_text())
    assert [(c["name"], c["passed"]) for c in claims] == [
        ("grasp_held", False),
        ("peak_force", True),
    ]
    metrics = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert metrics["claims"] == claims and metrics["grasp_held"] is False


@pytest.mark.slow
def test_the_shipped_ideal_grasp_meets_its_claims_in_run_and_report(cli, tmp_path) -> None:
    log = tmp_path / "ideal.mcap"
    out = cli("run", IDEAL, "-q", "--out", str(log))
    assert out.returncode == 0, out.stderr
    assert "claims: 5 of 5 met" in out.stderr
    rep = cli("report", str(log), "--out", str(tmp_path / "rep"))
    assert rep.returncode == 0, rep.stderr
    claims = json.loads((tmp_path / "rep" / "claims.json").read_text())
    assert len(claims) == 5 and all(c["passed"] for c in claims)
