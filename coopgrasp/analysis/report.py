"""`coopgrasp report`: metrics.json and the paper's figures (Figs. 7-12) from a log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from coopgrasp.analysis.claims import ClaimResult, check_claims
from coopgrasp.analysis.contacts import cone_fraction, cone_usage
from coopgrasp.analysis.metrics import RunMetrics, compute_metrics, tilt_deg
from coopgrasp.config.claims import ExpectConfig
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
    object_pose_figure(data, out, save)
    friction_cone_figure(data, out, save)
    return paths


def object_pose_figure(data: LogData, out: Path, save) -> None:
    """object_pose.png: the object's tilt from its start and its roll, pitch, yaw (deg), from
    /object/pose (nothing when the log has no orientation)."""
    if data.object_quat is None or not data.count:
        return
    import matplotlib.pyplot as plt

    q = data.object_quat
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    pitch = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0)))
    yaw = np.degrees(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    fig, ax = plt.subplots(figsize=(8, 2.8))
    ax.plot(data.t_s, tilt_deg(q), "k", label="tilt from start")
    for values, label in ((roll, "roll"), (pitch, "pitch"), (yaw, "yaw")):
        ax.plot(data.t_s, values - values[0], lw=0.8, label=label)
    ax.set_ylabel("object rotation (deg)")
    ax.set_xlabel("t (s)")
    _events(ax, data)
    ax.legend(loc="best", fontsize=8)
    save(fig, "object_pose.png")


def friction_cone_figure(data: LogData, out: Path, save) -> None:
    """friction_cone.png: |f_t| / (mu f_n) of each true contact, 1 = the cone's edge
    (nothing when the log carries no contact forces)."""
    friction = friction_of(data)
    frac = cone_fraction(data, friction) if friction else None
    if frac is None:
        return
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 2.8))
    for i, name in enumerate(data.robot_names):
        ax.plot(data.t_s, frac[:, i], lw=0.8, label=name)
    ax.axhline(1.0, color="tab:red", ls="--", lw=1, label="cone edge (slides)")
    ax.set_ylim(0, 1.1)
    ax.set_ylabel(f"|f_t| / (mu f_n), mu = {friction:g}")
    ax.set_xlabel("t (s)")
    _events(ax, data)
    ax.legend(loc="best", fontsize=8)
    save(fig, "friction_cone.png")


def log_claims(data: LogData) -> list[ClaimResult]:
    """The claims the logged experiment declared (its `expect:`), judged on the log alone."""
    expect = ExpectConfig.model_validate(data.experiment.get("expect") or {})
    if not expect.any:
        return []
    return check_claims(expect, data, data.events, data.width_m, friction=friction_of(data))


def friction_of(data: LogData) -> float | None:
    """The logged experiment's object friction coefficient mu (None if not given)."""
    obj = data.experiment.get("object") or {}
    return obj.get("friction")


def write_report(data: LogData, out: Path) -> tuple[RunMetrics, list[Path], list[ClaimResult]]:
    """metrics.json, claims.json and figures for one log, into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    metrics = compute_metrics(data, data.events, data.width_m)
    claims = log_claims(data)
    usage = cone_usage(data, data.events, friction_of(data))
    (out / "claims.json").write_text(
        json.dumps([c.as_dict() for c in claims], indent=2, default=float)
    )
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
        "friction_cone": None if usage is None else [u.as_dict() for u in usage],
        "claims": [c.as_dict() for c in claims],
    }
    (out / "metrics.json").write_text(json.dumps(doc, indent=2, default=float))
    return metrics, figures(data, out), claims
