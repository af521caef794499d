"""The map of a sweep: heatmaps over its first two axes, a table, the region where it holds."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

METRICS = [
    ("grasp_held", "grasp held (1 = yes)"),
    ("settling_time_s", "settling time to ±5 % (s)"),
    ("peak_force_n", "peak force (N)"),
    ("steady_state_error_n", "steady-state |error| (N)"),
]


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
    if value in ("True", "False") or not math.isfinite(v) or isinstance(value, bool):
        return "" if value in (None, "") else str(value)
    if key.endswith("_s"):
        return f"{v:.3f}"
    return f"{v:.4g}"


def read_summary(folder: Path) -> list[dict[str, Any]]:
    """The rows of summary.csv."""
    with open(folder / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))


def sweep_report(
    folder: Path, axes: list[str] | None = None, out: Path | None = None
) -> tuple[list[Path], str]:
    """Heatmaps and a markdown table (report.md) of a sweep folder, written into `out` (default:
    the folder itself); returns (paths, region)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_summary(folder)
    out = folder if out is None else out
    out.mkdir(parents=True, exist_ok=True)
    keys = [k for k in rows[0] if k not in ("point", "key", "status", "error")]
    axes = (
        axes
        or [k for k in keys if k not in {m for m, _ in METRICS} | {"slip_mm", "first_contact_s"}][
            :2
        ]
    )
    xs = sorted({_num(r[axes[0]]) for r in rows})
    ys = sorted({_num(r[axes[1]]) for r in rows}) if len(axes) > 1 else [0.0]
    paths = []
    for metric, title in METRICS:
        grid = np.full((len(ys), len(xs)), np.nan)
        for r in rows:
            i = ys.index(_num(r[axes[1]])) if len(axes) > 1 else 0
            grid[i, xs.index(_num(r[axes[0]]))] = _num(r.get(metric))
        fig, ax = plt.subplots(figsize=(7, 5.5))
        im = ax.imshow(
            grid,
            origin="lower",
            aspect="auto",
            cmap="RdYlGn" if metric == "grasp_held" else "viridis",
        )
        ax.set_xticks(range(len(xs)), [f"{x:.4g}" for x in xs], rotation=45)
        ax.set_yticks(range(len(ys)), [f"{y:.4g}" for y in ys])
        ax.set_xlabel(axes[0])
        ax.set_ylabel(axes[1] if len(axes) > 1 else "")
        ax.set_title(title)
        fig.colorbar(im, ax=ax)
        for (i, j), v in np.ndenumerate(grid):
            if np.isfinite(v):
                ax.text(j, i, f"{v:.2g}", ha="center", va="center", fontsize=7, color="w")
        fig.tight_layout()
        path = out / f"map_{metric}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    held = [r for r in rows if _num(r.get("grasp_held")) == 1.0]
    if held:
        spans = []
        for a in axes:
            vals = [_num(r[a]) for r in held]
            spans.append(f"{a} in [{min(vals):.4g}, {max(vals):.4g}]")
        region = f"the grasp held in {len(held)} of {len(rows)} runs; held runs span " + " x ".join(
            spans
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
