"""The sweep's maps and table: written where --out says, numbers rounded for reading."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from PIL import Image
from typer.testing import CliRunner

from coopgrasp.cli import app

ROWS = [
    {
        "point": i,
        "key": f"k{i}",
        "stiffness_n_per_m": k,
        "position_error_m": dx,
        "status": "completed" if i != 3 else "failed",
        "error": "" if i != 3 else "RuntimeError: boom",
        "grasp_held": "" if i == 3 else str(k > 200),
        "settling_time_s": "" if i == 3 else 1.8170000000000002 + i,
        "peak_force_n": "" if i == 3 else 1.0 + 0.123456789 * i,
        "steady_state_error_n": "" if i == 3 else 0.00012345 * i,
        "slip_mm": "" if i == 3 else 0.0,
        "first_contact_s": "" if i == 3 else 0.5,
    }
    for i, (k, dx) in enumerate([(160.0, -0.01), (160.0, 0.01), (4000.0, -0.01), (4000.0, 0.01)])
]


def _sweep_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "sweep"
    folder.mkdir()
    with open(folder / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(ROWS[0]))
        w.writeheader()
        w.writerows(ROWS)
    return folder


@pytest.mark.slow
def test_report_of_a_sweep_honours_out(tmp_path) -> None:
    folder = _sweep_folder(tmp_path)
    out = tmp_path / "elsewhere"
    result = CliRunner().invoke(app, ["report", str(folder), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "4 maps (PDF and PNG) and report.md" in result.stdout
    assert (out / "report.md").is_file() and list(out.glob("map_*.png"))
    assert sorted(p.name for p in folder.iterdir()) == ["summary.csv"]  # nothing written there
    assert sorted(p.name for p in out.glob("map_*.pdf")) == [
        "map_grasp_held.pdf",
        "map_peak_force_n.pdf",
        "map_settling_time_s.pdf",
        "map_steady_state_error_n.pdf",
    ]
    for png in out.glob("map_*.png"):
        assert Image.open(png).info["dpi"][0] >= 200
    assert (out / "map_grasp_held.pdf").read_bytes().startswith(b"%PDF")
    assert (
        "the grasp held in 1 of 4 runs; held runs span object stiffness K_o (N/m) in "
        "[4000, 4000] x object position error (mm) in [-10, -10]"
    ) in result.stdout
    table = (out / "report.md").read_text()
    assert "1.8170000000000002" not in table and "| 1.817 |" in table
    assert "| 1.123 |" in table  # 4 significant digits
    assert "failed" in table
