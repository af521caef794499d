"""`coopgrasp report`: metrics.json and the paper's figures (Figs. 7-12) from a log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from coopgrasp.analysis.metrics import RunMetrics, compute_metrics, rounded
from coopgrasp.recording.reader import LogData


def _events(ax, data: LogData) -> None:
    for e in data.events:
        style = {"color": "tab:red" if e.level >= 2 else "0.5", "lw": 0.8, "ls": ":"}
        ax.axvline(e.t_s, **style)


def figures(data: LogData, out: Path) -> list[Path]:
    """Write the PNG figures; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = data.t_s
    names = data.robot_names
    paths: list[Path] = []

    def save(fig, name: str) -> None:
        path = out / name
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)

    # Fig. 7/10: Cartesian trajectories X_d, X_c, X along the grasp axis (world x)
    fig, axes = plt.subplots(
        len(names), 1, figsize=(8, 2.6 * len(names)), sharex=True, squeeze=False
    )
    for i, name in enumerate(names):
        ax = axes[i, 0]
        ax.plot(t, data.x_d[:, i, 0] * 1e3, "--", label="X_d")
        ax.plot(t, data.x_c[:, i, 0] * 1e3, label="X_c")
        ax.plot(t, data.x[:, i, 0] * 1e3, label="X")
        ax.set_ylabel(f"{name} x (mm)")
        _events(ax, data)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    save(fig, "cartesian.png")

    # Fig. 8: forces against F_r
    fig, axes = plt.subplots(
        len(names), 1, figsize=(8, 2.6 * len(names)), sharex=True, squeeze=False
    )
    for i, name in enumerate(names):
        ax = axes[i, 0]
        ax.plot(t, data.force[:, i], label="F measured")
        if np.isfinite(data.force_true[:, i]).any():
            ax.plot(t, data.force_true[:, i], lw=0.8, alpha=0.7, label="F true")
        ax.plot(t, data.force_ref[:, i], "k--", lw=1, label="F_r")
        ax.set_ylabel(f"{name} F (N)")
        _events(ax, data)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("t (s)")
    save(fig, "forces.png")

    # Fig. 9/12: X_r, and H against W
    rows = 2 if data.separation is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.8 * rows), sharex=True, squeeze=False)
    for i, name in enumerate(names):
        axes[0, 0].plot(t, data.x_r[:, i] * 1e3, label=f"X_r {name}")
    axes[0, 0].set_ylabel("X_r (mm)")
    axes[0, 0].legend(loc="best", fontsize=8)
    _events(axes[0, 0], data)
    if data.separation is not None:
        ax = axes[1, 0]
        ax.plot(t, data.separation * 1e3, label="H")
        if data.width_m is not None:
            ax.axhline(data.width_m * 1e3, color="k", ls="--", lw=1, label="W")
        ax.set_ylabel("separation (mm)")
        ax.legend(loc="best", fontsize=8)
        _events(ax, data)
    axes[-1, 0].set_xlabel("t (s)")
    save(fig, "offsets_separation.png")

    # Fig. 11: force errors
    fig, ax = plt.subplots(figsize=(8, 2.8))
    for i, name in enumerate(names):
        ax.plot(t, data.error[:, i], label=f"E {name}")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_ylabel("E = F_r - F (N)")
    ax.set_xlabel("t (s)")
    _events(ax, data)
    ax.legend(loc="best", fontsize=8)
    save(fig, "errors.png")

    # the object: position along gravity (slip) and along the grasp axis
    fig, ax = plt.subplots(figsize=(8, 2.8))
    ax.plot(t, (data.object[:, 2] - data.object[0, 2]) * 1e3, label="z - z0 (slip)")
    ax.plot(t, (data.object[:, 0] - data.object[0, 0]) * 1e3, label="x - x0")
    ax.set_ylabel("object (mm)")
    ax.set_xlabel("t (s)")
    _events(ax, data)
    ax.legend(loc="best", fontsize=8)
    save(fig, "object.png")
    return paths


def write_report(data: LogData, out: Path) -> tuple[RunMetrics, list[Path]]:
    """metrics.json and figures for one log, into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    metrics = compute_metrics(data, data.events, data.width_m)
    doc = {
        "log": str(data.path),
        "experiment": data.metadata.get("coopgrasp", {}).get("experiment"),
        "finalized": data.finalized,
        "duration_s": float(data.t_s[-1]) if data.count else 0.0,
        "events": [
            {"t_s": e.t_s, "name": e.name, "level": e.level, "values": e.values}
            for e in data.events
        ],
        **metrics.as_dict(),
    }
    dt_s = float(np.median(np.diff(data.t_ns))) / 1e9 if data.count > 1 else 1e-3
    doc = rounded(doc, dt_s)
    (out / "metrics.json").write_text(json.dumps(doc, indent=2, default=float))
    return metrics, figures(data, out)
