"""Sweeps: expansion, validation up front, isolated failures, resume, the map."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from coopgrasp.analysis.sweep import SweepConfig, expand, run_sweep, validate_points
from coopgrasp.config.load import validate_doc
from coopgrasp.config.yamldoc import parse_file
from tests.conftest import ROOT

SWEEP = f"""
name: small
base: {ROOT}/experiments/ideal_grasp.yaml
overrides: [duration_s=3, "events=[]"]
axes:
  - {{path: object.stiffness_n_per_m, values: [0.5, 1.0, 6.0], scale: 800.0, label: k}}
  - {{path: "object.position_m[0]", linspace: {{start: -0.004, stop: 0.004, num: 2}}, label: dx}}
"""


def _load(write, text=SWEEP):
    return validate_doc(parse_file(write("sweep.yaml", text)), SweepConfig)


def test_grid_expansion_and_overrides(write) -> None:
    points = expand(_load(write))
    assert len(points) == 6
    assert points[0].values == {"k": 400.0, "dx": -0.004}
    assert points[0].overrides[-2:] == [
        "object.stiffness_n_per_m=400.0",
        "object.position_m[0]=-0.004",
    ]
    assert len({p.key for p in points}) == 6


def test_a_bad_combination_is_reported_up_front_with_its_values(write, registries) -> None:
    sweep = _load(write, SWEEP.replace("values: [0.5, 1.0, 6.0]", "values: [0.5, -1.0]"))
    problems = validate_points(sweep, expand(sweep), registries)
    assert problems and all("k=-800.0" in p and "object.stiffness_n_per_m" in p for p in problems)


@pytest.mark.slow
def test_run_resume_and_summary(write, tmp_path) -> None:
    sweep = _load(write)
    out = tmp_path / "out"
    rows = run_sweep(sweep, out, workers=2)
    assert len(rows) == 6
    with open(out / "summary.csv") as f:
        table = list(csv.DictReader(f))
    assert [int(r["point"]) for r in table] == list(range(6))
    by = {(float(r["k"]), float(r["dx"])): r for r in table}
    assert (
        by[(800.0, 0.004)]["status"] == "completed" and by[(800.0, 0.004)]["grasp_held"] == "True"
    )
    assert by[(4800.0, -0.004)]["status"] == "safe_stop"  # too stiff for this pinch: over max_force
    # interrupted sweep: forget two points, rerun, only those two run again
    lines = (out / "points.jsonl").read_text().splitlines()
    (out / "points.jsonl").write_text("\n".join(lines[:4]) + "\n")
    calls = []
    rows = run_sweep(sweep, out, workers=1, progress=lambda done, total: calls.append(done))
    assert len(rows) == 6 and calls[0] == 4 and calls[-1] == 6
    assert len((out / "points.jsonl").read_text().splitlines()) == 6
    keys = [json.loads(line)["key"] for line in (out / "points.jsonl").read_text().splitlines()]
    assert len(set(keys)) == 6


def test_a_failing_point_is_isolated(write, tmp_path) -> None:
    text = SWEEP.replace(
        'overrides: [duration_s=3, "events=[]"]',
        'overrides: [duration_s=3, "events=[]", "robots.serial.start_position_m=[0.5, 0.25, 0.1]"]',
    )
    sweep = _load(write, text)
    rows = run_sweep(sweep, tmp_path / "o", workers=1)
    assert len(rows) == 6  # every point has a row whatever happened to it


@pytest.mark.slow
def test_cli_sweep_and_map(write, tmp_path) -> None:
    path = write("sweep.yaml", SWEEP)
    out = tmp_path / "cli"
    proc = subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", "sweep", str(path), "-j", "2", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "6 runs" in proc.stdout and "the grasp held in 4 of 6 runs" in proc.stdout
    assert {p.name for p in out.glob("map_*.png")} == {
        "map_grasp_held.png",
        "map_settling_time_s.png",
        "map_peak_force_n.png",
        "map_steady_state_error_n.png",
    }
    assert (out / "summary.parquet").exists() and (out / "report.md").exists()
    again = subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", "report", str(out)], capture_output=True, text=True
    )
    assert again.returncode == 0 and "4 maps" in again.stdout


@pytest.mark.slow
def test_pybullet_4x4_grid(write, tmp_path) -> None:
    text = f"""
name: pb
base: {ROOT}/experiments/stable_grasp.yaml
overrides: [duration_s=9, "events=[{{type: withdraw_support, when: {{all_forces_above_n: 0.8, hold_s: 0.5}}}}]"]
axes:
  - {{path: object.stiffness_n_per_m, values: [0.3, 0.8, 1.5, 3.0], scale: 800.0, label: k}}
  - {{path: "object.position_m[0]", values: [-0.002, 0.001, 0.004, 0.008], label: x}}
"""
    rows = run_sweep(_load(write, text), tmp_path / "pb", workers=2)
    assert len(rows) == 16
    assert all(r["status"] == "completed" for r in rows), [r.get("error") for r in rows]
    assert all(r["grasp_held"] for r in rows)


@pytest.mark.slow
def test_ray_executor_gives_the_same_rows_as_local(write, tmp_path) -> None:
    pytest.importorskip("ray", reason="the ray extra is not installed")  # the test extra has it
    sweep = _load(write)
    local = run_sweep(sweep, tmp_path / "local", workers=2, executor="local")
    remote = run_sweep(sweep, tmp_path / "ray", workers=2, executor="ray")
    import ray

    ray.shutdown()

    def key(rows):
        return sorted(json.dumps(r, sort_keys=True, default=float) for r in rows)

    assert key(local) == key(remote)


@pytest.mark.slow
def test_the_shipped_10x10_robustness_map(tmp_path) -> None:
    out = tmp_path / "map"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "coopgrasp.cli",
            "sweep",
            str(ROOT / "experiments/robustness_sweep.yaml"),
            "-j",
            "2",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 100 and all(r["status"] in ("completed", "safe_stop") for r in rows)
    held = [r for r in rows if r["grasp_held"] == "True"]
    assert len(held) >= 70  # the paper's claim: robust over most of the map
    assert len(list(out.glob("map_*.png"))) == 4


def test_a_sweep_of_too_many_points_is_refused_before_anything_is_made(write) -> None:
    from coopgrasp.analysis.sweep import MAX_POINTS
    from coopgrasp.config.errors import ConfigError

    big = SWEEP.replace("values: [0.5, 1.0, 6.0]", "linspace: {start: 0.5, stop: 6, num: 100000}")
    with pytest.raises(ValueError, match=f"at most {MAX_POINTS}"):
        expand(_load(write, big))
    with pytest.raises(ConfigError, match="less than or equal to 100000"):
        _load(write, SWEEP.replace("num: 2", "num: 1000000000"))
