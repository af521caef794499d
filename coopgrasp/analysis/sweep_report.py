"""The map of a sweep: heatmaps over its first two axes, a table, the region where it holds.

Each map is a PDF (vector) and a PNG at `DPI`, its axes labelled in display units taken from the
unit suffix of each column's name (`_m` in mm, `_n_per_m` in N/m, ...), the cells of failed runs
hatched and of runs without a value (never settled) grey, both in a legend, and the region where
the grasp held outlined on every map.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp.analysis.report import DPI, STYLE

METRICS = [
    ("grasp_held", "grasp held", ""),
    ("settling_time_s", "settling time to ±5 % of F_r", "s"),
    ("peak_force_n", "peak force", "N"),
    ("steady_state_error_n", "steady-state |F - F_r|", "N"),
]
#: unit suffix of a column name -> (unit shown, factor from the stored SI value)
UNITS = [
    ("_n_per_m", "N/m", 1.0),
    ("_n_s_per_m", "N s/m", 1.0),
    ("_mm", "mm", 1.0),
    ("_m", "mm", 1e3),
    ("_s", "s", 1.0),
    ("_n", "N", 1.0),
    ("_hz", "Hz", 1.0),
    ("_kg", "kg", 1.0),
    ("_rad", "rad", 1.0),
    ("_percent", "%", 1.0),
]
NAMES = {"stiffness": "object stiffness K_o", "position_error": "object position error"}


def display(column: str) -> tuple[str, float]:
    """(axis label, factor) of a summary column: 'position_error_m' -> ('... (mm)', 1000)."""
    base = column.rsplit(".", 1)[-1]
    for suffix, unit, factor in UNITS:
        if base.endswith(suffix):
            name = base[: -len(suffix)]
            return f"{NAMES.get(name, name.replace('_', ' '))} ({unit})", factor
    return base.replace("_", " "), 1.0


def _num(v: Any) -> float:
    if v in (None, ""):
        return math.nan
    if v in ("True", "False"):
        return 1.0 if v == "True" else 0.0
    try:
        return float(v)
    except ValueError:
        return math.nan


def _cell(key: str, value: Any) -> str:
    """A table cell: times to the millisecond, other numbers to 4 significant digits."""
    v = _num(value)
    if value in ("True", "False") or isinstance(value, bool):
        return str(value)
    if not math.isfinite(v):
        return "" if value in (None, "") else ("-" if str(value).lower() == "nan" else str(value))
    if key.endswith("_s"):
        return f"{v:.3f}"
    return f"{v:.4g}"


def _tick(v: float) -> str:
    """A tick label: 3 significant digits, plain notation (1010, not 1.01e+03), a true minus."""
    x = float(f"{v:.3g}")
    text = str(int(x)) if x == int(x) else f"{x:f}".rstrip("0")
    return text.replace("-", "\u2212")


def read_summary(folder: Path) -> list[dict[str, Any]]:
    """The rows of summary.csv."""
    with open(folder / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))


def _outline(ax: Any, held: np.ndarray) -> None:
    """Draw the boundary of the held cells (cell edges, not an interpolated contour)."""
    ny, nx = held.shape
    segments = []
    for i in range(ny):
        for j in range(nx):
            if not held[i, j]:
                continue
            for di, dj, seg in (
                (-1, 0, [(j - 0.5, i - 0.5), (j + 0.5, i - 0.5)]),
                (1, 0, [(j - 0.5, i + 0.5), (j + 0.5, i + 0.5)]),
                (0, -1, [(j - 0.5, i - 0.5), (j - 0.5, i + 0.5)]),
                (0, 1, [(j + 0.5, i - 0.5), (j + 0.5, i + 0.5)]),
            ):
                a, b = i + di, j + dj
                if not (0 <= a < ny and 0 <= b < nx) or not held[a, b]:
                    segments.append(seg)
    if segments:
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection(segments, colors="k", linewidths=2.0, zorder=3))


def sweep_report(
    folder: Path, axes: list[str] | None = None, out: Path | None = None
) -> tuple[list[Path], str]:
    """Heatmaps (PDF, PNG) and a markdown table (report.md) of a sweep folder, written into
    `out` (default: the folder itself); returns (paths, region)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    rows = read_summary(folder)
    out = folder if out is None else out
    out.mkdir(parents=True, exist_ok=True)
    keys = [k for k in rows[0] if k not in ("point", "key", "status", "error")]
    metric_names = {m for m, *_ in METRICS} | {"slip_mm", "first_contact_s"}
    axes = axes or [k for k in keys if k not in metric_names][:2]
    xs = sorted({_num(r[axes[0]]) for r in rows})
    ys = sorted({_num(r[axes[1]]) for r in rows}) if len(axes) > 1 else [0.0]

    def where(r: dict[str, Any]) -> tuple[int, int]:
        i = ys.index(_num(r[axes[1]])) if len(axes) > 1 else 0
        return i, xs.index(_num(r[axes[0]]))

    failed = np.zeros((len(ys), len(xs)), bool)
    stopped = np.zeros((len(ys), len(xs)), bool)
    held = np.zeros((len(ys), len(xs)), bool)
    for r in rows:
        failed[where(r)] = r.get("status") == "failed"
        stopped[where(r)] = r.get("status") == "safe_stop"
        held[where(r)] = _num(r.get("grasp_held")) == 1.0
    xlabel, xf = display(axes[0])
    ylabel, yf = display(axes[1]) if len(axes) > 1 else ("", 1.0)
    paths = []
    with plt.rc_context(STYLE | {"axes.grid": False}):
        for metric, title, unit in METRICS:
            grid = np.full((len(ys), len(xs)), np.nan)
            for r in rows:
                grid[where(r)] = _num(r.get(metric))
            fig, ax = plt.subplots(figsize=(6.0, 4.8), layout="constrained")
            ax.set_facecolor("0.85")  # a cell without a value shows the background
            binary = metric == "grasp_held"
            cmap = matplotlib.colormaps["RdYlGn" if binary else "viridis"]
            im = ax.imshow(
                grid,
                origin="lower",
                aspect="auto",
                cmap=cmap,
                vmin=0 if binary else None,
                vmax=1 if binary else None,
                interpolation="nearest",
            )
            for i, j in zip(*np.nonzero(failed), strict=True):
                ax.add_patch(
                    plt.Rectangle(
                        (j - 0.5, i - 0.5),
                        1,
                        1,
                        facecolor="white",
                        hatch="xxx",
                        edgecolor="0.45",
                        lw=0,
                        zorder=2,
                    )
                )
            for i, j in zip(*np.nonzero(stopped), strict=True):
                ax.add_patch(
                    plt.Rectangle(
                        (j - 0.5, i - 0.5),
                        1,
                        1,
                        fill=False,
                        hatch="///",
                        edgecolor="0.15",
                        lw=0,
                        zorder=2,
                    )
                )
            _outline(ax, held)
            step = max(1, math.ceil(len(xs) / 10))
            ax.set_xticks(range(0, len(xs), step), [_tick(x * xf) for x in xs[::step]])
            if len(xs[::step]) > 6:
                ax.tick_params(axis="x", labelrotation=45)
            ystep = max(1, math.ceil(len(ys) / 12))
            ax.set_yticks(range(0, len(ys), ystep), [_tick(y * yf) for y in ys[::ystep]])
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            if len(axes) == 1:
                ax.set_yticks([])
            ax.set_title(f"{title}{f' ({unit})' if unit else ''}: sweep '{folder.name}'")
            if binary:
                ax.legend(
                    handles=[
                        Patch(color=cmap(1.0), label="held"),
                        Patch(color=cmap(0.0), label="not held"),
                    ],
                    loc="upper left",
                    bbox_to_anchor=(1.01, 1.0),
                    frameon=False,
                )
            else:
                cbar = fig.colorbar(im, ax=ax, shrink=0.8)
                cbar.set_label(f"{title} ({unit})" if unit else title)
            for (i, j), v in np.ndenumerate(grid):
                if np.isfinite(v) and not failed[i, j]:
                    shade = im.norm(v) if np.isfinite(im.norm(v)) else 0.5
                    text = ("yes" if v else "no") if binary else f"{v:.2g}"
                    ax.text(
                        j,
                        i,
                        text,
                        ha="center",
                        va="center",
                        fontsize=6.5,
                        color="w" if (binary or shade < 0.55) else "k",
                        zorder=4,
                    )
            key = [
                plt.Line2D([], [], color="k", lw=2.0, label="region where the grasp held"),
                Patch(facecolor="white", hatch="xxx", edgecolor="0.45", label="run failed"),
            ]
            if stopped.any():
                key.append(Patch(fill=False, hatch="///", edgecolor="0.15", label="safety stop"))
            if not binary:
                key.append(Patch(facecolor="0.85", label="no value (e.g. never settled)"))
            fig.legend(handles=key, loc="outside lower center", ncols=2, frameon=False)
            for suffix in (".pdf", ".png"):
                path = out / f"map_{metric}{suffix}"
                fig.savefig(path, dpi=DPI)
                paths.append(path)
            plt.close(fig)
    held_rows = [r for r in rows if _num(r.get("grasp_held")) == 1.0]
    if held_rows:
        spans = []
        for a in axes:
            label, f = display(a)
            vals = [_num(r[a]) * f for r in held_rows]
            spans.append(f"{label} in [{min(vals):.4g}, {max(vals):.4g}]")
        region = (
            f"the grasp held in {len(held_rows)} of {len(rows)} runs; held runs span "
            + " x ".join(spans)
        )
    else:
        region = f"the grasp held in none of the {len(rows)} runs"
    lines = [
        f"# Sweep {folder.name}",
        "",
        region,
        "",
        "| " + " | ".join(keys + ["status"]) + " |",
        "|" + "---|" * (len(keys) + 1),
    ]
    for r in rows:
        lines.append("| " + " | ".join(_cell(k, r.get(k, "")) for k in keys + ["status"]) + " |")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return paths, region
