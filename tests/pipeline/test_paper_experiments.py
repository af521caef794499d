"""The paper's two experiments in pybullet, held to the paper's claims (slow end-to-end runs)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from coopgrasp.analysis.metrics import compute_metrics
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT

pytestmark = pytest.mark.slow


def test_stable_grasp_settles_recovers_and_holds(tmp_path, cli) -> None:
    """`coopgrasp run` then `coopgrasp report`, as a user would (paper section 6.2, Figs. 7-9)."""
    log = tmp_path / "stable.mcap"
    ran = cli("run", ROOT / "experiments/stable_grasp.yaml", "--out", log, "-q", cwd=tmp_path)
    assert ran.returncode == 0, ran.stderr
    assert "grasp held" in ran.stderr
    rep = cli("report", log, "--out", tmp_path / "rep")
    assert rep.returncode == 0, rep.stderr
    m = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert {p.name for p in (tmp_path / "rep").glob("*.png")} >= {
        "forces.png",
        "cartesian.png",
        "offsets_separation.png",
        "errors.png",
    }
    assert m["perturbations_s"] == [24.0]
    for f in m["forces"]:
        assert f["settling_time_s"] is not None and f["settling_time_s"] < 24.0
        assert abs(f["steady_state_error_n"]) < 0.05  # within +-5 % of 1 N before the push
        assert f["recovery_s"][0] is not None and f["recovery_s"][0] < 3.0  # back within 3 s
        assert abs(f["final_force_n"] - 1.0) < 0.05
    assert m["max_separation_in_hold_m"] < m["width_m"]  # H < W throughout the hold
    assert m["slip_m"] < 0.005 and m["grasp_held"]


def test_transport_tracks_the_sinusoid_while_holding(registries) -> None:
    """Paper section 6.3 (Figs. 10-12): contact within seconds, small force error while moving."""
    loaded = load_experiment(ROOT / "experiments" / "transport.yaml", registries)
    runtime = build(loaded, registries)
    result = run(runtime)
    assert result.status == "completed"
    h = runtime.history
    m = compute_metrics(h, result.events, runtime.grasp_width_m)
    for f in m.forces:  # the paper: contact at about 4 s, the sinusoid tracked before it
        assert f.first_contact_s is not None and 3.5 < f.first_contact_s < 4.5
    t = h.t_s
    sine = next(
        term
        for term in runtime.experiment.robots["parallel"].trajectory.terms
        if term.type == "sinusoid"
    )
    assert sine.start_s + sine.ramp_s < min(f.first_contact_s for f in m.forces)
    moving = t >= 20.0  # the transport after the forces converged
    rms = np.sqrt(np.mean(h.error[: h.count][moving] ** 2, axis=0))
    assert np.all(rms < 0.02), rms
    # the block went along: its x swing matches the commanded amplitude
    swing = (h.object[: h.count][moving, 0].max() - h.object[: h.count][moving, 0].min()) / 2
    assert swing == pytest.approx(sine.amplitude_m, rel=0.15)
    assert m.slip_m < 0.005 and m.grasp_held


@pytest.mark.parametrize(
    ("stiffness_factor", "offset_mm"),
    [(0.3, -5.0), (0.3, 5.0), (3.0, -5.0), (3.0, 5.0), (1.0, 0.0)],
)
def test_robust_to_unknown_stiffness_and_position(registries, stiffness_factor, offset_mm) -> None:
    """The paper's claim: robust to object stiffness and position, as far as contact happens."""
    overrides = [
        "duration_s=25",
        "events=[{type: withdraw_support, when: {all_forces_above_n: 0.8, hold_s: 0.5}}]",
        f"object.stiffness_n_per_m={800 * stiffness_factor}",
        f"object.position_m=[{0.003 + offset_mm / 1000}, 0.25, 0.10]",
    ]
    loaded = load_experiment(ROOT / "experiments" / "stable_grasp.yaml", registries, overrides)
    runtime = build(loaded, registries)
    result = run(runtime)
    assert result.status == "completed"
    m = compute_metrics(runtime.history, result.events, runtime.grasp_width_m)
    assert m.grasp_held, m
    for f in m.forces:
        assert f.settling_time_s is not None, f
        assert abs(f.final_force_n - 1.0) < 0.05, f


def test_impossible_first_contact_fails_clearly(tmp_path, cli) -> None:
    """The block is 6 cm away from where the fingers pinch: no contact, a clear failure, no hang."""
    proc = cli(
        "run",
        ROOT / "experiments/stable_grasp.yaml",
        "--no-log",
        "-q",
        "--duration",
        "6",
        "--set",
        "object.position_m=[0.09, 0.25, 0.10]",
        "--set",
        "events=[]",
    )
    assert proc.returncode == 1
    assert "never touched the object" in proc.stderr
    assert "Traceback" not in proc.stderr
