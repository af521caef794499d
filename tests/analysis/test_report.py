"""`coopgrasp report`: figures a paper can use (PDF and PNG >= 200 dpi, titled, events named,
X_c told from X, every task coordinate), and sweep maps in display units."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from coopgrasp.analysis.report import build_figures, markers
from coopgrasp.analysis.sweep_report import display
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from coopgrasp.recording.reader import read_log
from tests.conftest import ROOT

STEMS = (
    "cartesian",
    "forces",
    "offsets_separation",
    "errors",
    "object",
    "summary",
    "object_pose",  # pybullet reports the block's orientation ...
    "friction_cone",  # ... and its true contacts (issue 18)
)


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    """3 s of stable_grasp in pybullet with the push moved in: every kind of marker."""
    from coopgrasp.builtins import default_registries

    registries = default_registries(plugins=False)
    loaded = load_experiment(
        ROOT / "experiments/stable_grasp.yaml",
        registries,
        # (no claims: 3 s cannot meet a 40 s run's; the figures are under test here)
        ["duration_s=3", "events[1].t_s=2.5", "expect={}"],
    )
    path = tmp_path_factory.mktemp("log") / "stable.mcap"
    assert run(build(loaded, registries), log_path=path).status == "completed"
    return path


@pytest.mark.slow
def test_report_writes_every_figure_as_pdf_and_high_resolution_png(log, tmp_path) -> None:
    out = tmp_path / "rep"
    proc = subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", "report", str(log), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "8 figures (PDF and PNG)" in proc.stdout
    for stem in STEMS:
        pdf = (out / f"{stem}.pdf").read_bytes()
        assert pdf.startswith(b"%PDF") and b"/Font" in pdf  # vector, with real text
        png = Image.open(out / f"{stem}.png")
        dpi = png.info["dpi"][0]
        assert dpi >= 200, (stem, dpi)
        assert png.size[0] >= 6.5 * 200, (stem, png.size)  # a two-column width at >= 200 dpi


def test_titles_name_the_paper_figures_and_events_are_labelled(log) -> None:
    import matplotlib.pyplot as plt

    data = read_log(log)
    assert [m.label for m in markers(data)] == ["support withdrawn", "push"]
    push = markers(data)[1]
    assert push.end_s == pytest.approx(2.9)  # a push is a span
    figs = build_figures(data)
    try:
        assert set(figs) == set(STEMS)
        titles = {k: f.get_suptitle() for k, f in figs.items()}
        assert "paper Figs. 7 and 10" in titles["cartesian"]
        assert "paper Fig. 8" in titles["forces"]
        assert "paper Figs. 9 and 12" in titles["offsets_separation"]
        assert "paper Fig. 11" in titles["errors"]
        assert all("stable_grasp" in t for t in titles.values())
        for stem, fig in figs.items():
            texts = [t.get_text() for ax in fig.axes for t in ax.texts]
            assert "support withdrawn" in texts and "push" in texts, stem
    finally:
        for f in figs.values():
            plt.close(f)


def test_cartesian_shows_every_task_coordinate_and_tells_x_c_from_x(log) -> None:
    import matplotlib.pyplot as plt

    data = read_log(log)
    figs = build_figures(data)
    try:
        fig = figs["cartesian"]
        labels = sorted(ax.get_ylabel() for ax in fig.axes if ax.axison and ax.get_ylabel())
        # both robots' task axes are x and y (five_bar [x, y]; planar_3r [x, y, yaw])
        assert labels == ["parallel x (mm)", "parallel y (mm)", "serial x (mm)", "serial y (mm)"]
        assert any("yaw" in ax.get_title(loc="left") for ax in fig.axes)  # said, not hidden
        for ax in (a for a in fig.axes if a.axison and a.get_ylabel()):
            lines = {
                ln.get_label(): ln for ln in ax.get_lines() if not ln.get_label().startswith("_")
            }
            x_c, x, x_d = lines["X_c commanded"], lines["X actual"], lines["X_d desired"]
            assert x_c.get_linewidth() >= 2.5 * x.get_linewidth()  # a band under the line
            assert x_c.get_color() != x.get_color()
            assert x_d.get_linestyle() != x.get_linestyle()
            assert x_c.get_zorder() <= x.get_zorder()
            assert np.ptp(x.get_ydata()) > 0
    finally:
        for f in figs.values():
            plt.close(f)


def test_display_units_of_sweep_columns() -> None:
    assert display("position_error_m") == ("object position error (mm)", 1e3)
    assert display("stiffness_n_per_m") == ("object stiffness K_o (N/m)", 1.0)
    assert display("object.damping_n_s_per_m") == ("damping (N s/m)", 1.0)
    assert display("gain") == ("gain", 1.0)


def test_the_held_region_is_outlined_along_cell_edges() -> None:
    import matplotlib.pyplot as plt

    from coopgrasp.analysis.sweep_report import _outline

    held = np.array([[1, 1, 0], [1, 0, 0]], bool)  # an L of three cells
    fig, ax = plt.subplots()
    try:
        _outline(ax, held)
        (lines,) = ax.collections
        segments = {tuple(map(tuple, np.round(s, 3))) for s in lines.get_segments()}
        assert len(segments) == 8  # the L's perimeter, in unit cell edges
        assert ((0.5, 0.5), (1.5, 0.5)) in segments  # above the held cell at (0, 1)
    finally:
        plt.close(fig)


def test_three_fingers_have_no_h_and_the_figures_say_so(tmp_path) -> None:
    import matplotlib.pyplot as plt

    from coopgrasp.builtins import default_registries

    registries = default_registries(plugins=False)
    loaded = load_experiment(
        ROOT / "experiments/three_fingers_ideal.yaml", registries, ["duration_s=1"]
    )
    path = tmp_path / "three.mcap"
    assert run(build(loaded, registries), log_path=path).status == "completed"
    figs = build_figures(read_log(path))
    try:
        texts = [t.get_text() for ax in figs["summary"].axes for t in ax.texts]
        assert any(t.startswith("no opposing pair of fingers") for t in texts)
        assert len(figs["offsets_separation"].axes) == 1  # X_r only
        assert len([ax for ax in figs["forces"].axes if ax.get_ylabel()]) == 3
    finally:
        for f in figs.values():
            plt.close(f)
