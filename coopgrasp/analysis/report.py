"""`coopgrasp report`: metrics.json and the paper's figures (Figs. 7-12) from a log.

Every figure is written twice: a PDF (vector, for the paper) and a PNG at `DPI` (for slides and
the web); each has a title naming what it shows and the paper figure it corresponds to, event
markers with their names (support withdrawn, push, safety stop, ...), and the same colour per
robot throughout. `summary.pdf/png` is one page with the key panels and the metrics.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coopgrasp.analysis.claims import ClaimResult, check_claims
from coopgrasp.analysis.contacts import cone_fraction, cone_usage
from coopgrasp.analysis.metrics import BAND, RunMetrics, compute_metrics, rounded, tilt_deg
from coopgrasp.config.claims import ExpectConfig
from coopgrasp.recording.reader import LogData

DPI = 220  # PNG resolution: >= 200 dpi at the printed size
WIDTH_IN = 7.0  # a two-column paper's text width
COLORS = ["#4682e6", "#e67832", "#3caa5a", "#b450b4"]  # the replay's robot colours
AXES = ("x", "y", "z")
STYLE = {
    "font.size": 8.5,
    "axes.titlesize": 9,
    "axes.labelsize": 8.5,
    "legend.fontsize": 7.5,
    "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "pdf.fonttype": 42,  # TrueType in the PDF: editable text, accepted by publishers
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.04,
}


@dataclass(frozen=True)
class Marker:
    """An event as drawn: a line at t_s (or a span to end_s) with a label."""

    t_s: float
    label: str
    color: str
    end_s: float | None = None


def markers(data: LogData) -> list[Marker]:
    """The events worth marking in a figure, in words (pushes and faults as spans)."""
    out: list[Marker] = []
    open_spans: dict[str, float] = {}
    for e in data.events:
        name = e.name
        if name.endswith(".start"):
            open_spans[name[: -len(".start")]] = e.t_s
            continue
        if name.endswith(".end") and name[: -len(".end")] in open_spans:
            base = name[: -len(".end")]
            start = open_spans.pop(base)
            label = "push" if base == "push_object" else base.replace("_", " ")
            out.append(
                Marker(start, label, "tab:purple" if base == "push_object" else "0.4", e.t_s)
            )
            continue
        if name == "withdraw_support":
            out.append(Marker(e.t_s, "support withdrawn", "0.35"))
        elif name == "set_object_stiffness":
            k = e.values.get("stiffness_n_per_m", "?")
            out.append(Marker(e.t_s, f"K_o -> {k} N/m", "0.35"))
        elif name == "safety.safe_stop":
            out.append(Marker(e.t_s, "safety stop", "tab:red"))
        elif e.level >= 2:
            out.append(Marker(e.t_s, name.replace("_", " "), "tab:red"))
    end = float(data.t_s[-1]) if data.count else 0.0
    for base, start in open_spans.items():  # a span still open at the end of the log
        label = "push" if base == "push_object" else base.replace("_", " ")
        out.append(Marker(start, label, "0.4", end))
    return sorted(out, key=lambda m: m.t_s)


def _mark(ax: Any, marks: list[Marker], labels: bool) -> None:
    """Draw the event markers on one panel; their names on the top panels only."""
    for m in marks:
        if m.end_s is not None:
            ax.axvspan(m.t_s, m.end_s, color=m.color, alpha=0.12, lw=0)
        ax.axvline(m.t_s, color=m.color, lw=0.8, ls="--")
        if labels:
            ax.annotate(
                m.label,
                xy=(m.t_s, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(2, -2),
                textcoords="offset points",
                rotation=90,
                ha="left",
                va="top",
                fontsize=6.5,
                color=m.color,
            )


def _task_axes(data: LogData) -> dict[str, list[int]]:
    """Per robot, the indices (0 x, 1 y, 2 z) of its translational task coordinates."""
    robots = data.experiment.get("robots", {})
    out = {}
    for name in data.robot_names:
        spec = robots.get(name, {}).get("spec") or {}
        axes = spec.get("task_axes", list(AXES)) if isinstance(spec, dict) else list(AXES)
        out[name] = [AXES.index(a) for a in axes if a in AXES] or [0]
    return out


def _rotational(data: LogData) -> dict[str, list[str]]:
    robots = data.experiment.get("robots", {})
    out = {}
    for name in data.robot_names:
        spec = robots.get(name, {}).get("spec") or {}
        axes = spec.get("task_axes", []) if isinstance(spec, dict) else []
        out[name] = [a for a in axes if a not in AXES]
    return out


def _has_separation(data: LogData) -> bool:
    """Whether the run has an opposing pair of fingers, so H (their distance) is defined."""
    return data.separation is not None and bool(np.isfinite(data.separation).any())


def _object_motion(ax: Any, t: np.ndarray, data: LogData, notes: tuple[str, str]) -> bool:
    """The object's slip along gravity (z) and motion along the grasp axis (x) from its start
    (mm), labelled with `notes` (z's, x's); False if the object is not observed."""
    if not (np.isfinite(data.object).all() and data.count):
        return False
    for k, name, color, ls, note in (
        (2, "z - z0", "0.2", "-", notes[0]),
        (0, "x - x0", "tab:purple", "-.", notes[1]),
    ):
        label = f"{name} ({note})" if note else name
        ax.plot(
            t,
            (data.object[:, k] - data.object[0, k]) * 1e3,
            color=color,
            lw=1.0,
            ls=ls,
            label=label,
        )
    ax.legend(loc="best", frameon=False)
    return True


def _title(fig: Any, what: str, paper: str, data: LogData, note: str = "") -> None:
    name = data.metadata.get("coopgrasp", {}).get("experiment") or data.path.stem
    fig.suptitle(f"{what}: {name}  ({paper})", fontsize=10, fontweight="bold")
    if note:
        fig.supxlabel(note, fontsize=7)


def _light(color: str, amount: float = 0.55) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    r, g, b = to_rgb(color)
    return (r + (1 - r) * amount, g + (1 - g) * amount, b + (1 - b) * amount)


def figures(data: LogData, out: Path, metrics: RunMetrics | None = None) -> list[Path]:
    """Write the figures as PDF and PNG into `out`; returns their paths (PDF, then PNG)."""
    import matplotlib.pyplot as plt

    paths: list[Path] = []
    with plt.rc_context(STYLE):
        for stem, fig in build_figures(data, metrics).items():
            for suffix in (".pdf", ".png"):
                path = out / f"{stem}{suffix}"
                fig.savefig(path, dpi=DPI)
                paths.append(path)
            plt.close(fig)
    return paths


def build_figures(data: LogData, metrics: RunMetrics | None = None) -> dict[str, Any]:
    """The report's matplotlib figures by file stem (cartesian, forces, offsets_separation,
    errors, object, summary); the caller saves and closes them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = data.t_s
    names = data.robot_names
    marks = markers(data)
    figs: dict[str, Any] = {}
    color = {n: COLORS[i % len(COLORS)] for i, n in enumerate(names)}

    def save(fig: Any, stem: str) -> None:
        figs[stem] = fig

    def finish(axes: list[Any]) -> None:
        for k, ax in enumerate(axes):
            _mark(ax, marks, labels=k == 0)
            ax.set_xlim(t[0], t[-1])
        axes[-1].set_xlabel("time t (s)")

    with plt.rc_context(STYLE):
        # Figs. 7/10: X_d, X_c and X, every translational task coordinate of each robot
        task = _task_axes(data)
        cols = sorted({a for axes in task.values() for a in axes})
        fig, grid = plt.subplots(
            len(names),
            len(cols),
            figsize=(WIDTH_IN, 1.9 * len(names) + 0.9),
            sharex=True,
            squeeze=False,
            layout="constrained",
        )
        for i, name in enumerate(names):
            for j, a in enumerate(cols):
                ax = grid[i, j]
                if a not in task[name]:
                    ax.set_axis_off()
                    ax.text(
                        0.5,
                        0.5,
                        f"{AXES[a]}: not a task\ncoordinate of {name}",
                        ha="center",
                        va="center",
                        transform=ax.transAxes,
                        fontsize=7,
                    )
                    continue
                ax.plot(
                    t,
                    data.x_c[:, i, a] * 1e3,
                    color=_light(color[name]),
                    lw=3.2,
                    label="X_c commanded",
                    solid_capstyle="butt",
                )
                ax.plot(t, data.x[:, i, a] * 1e3, color=color[name], lw=1.0, label="X actual")
                ax.plot(
                    t,
                    data.x_d[:, i, a] * 1e3,
                    color="k",
                    lw=0.9,
                    ls=(0, (4, 2)),
                    label="X_d desired",
                )
                ax.set_ylabel(f"{name} {AXES[a]} (mm)")
                ax.ticklabel_format(axis="y", useOffset=False)
        for j in range(len(cols)):
            col = [grid[i, j] for i in range(len(names)) if grid[i, j].axison]
            for k, ax in enumerate(col):
                _mark(ax, marks, labels=k == 0)
                ax.set_xlim(t[0], t[-1])
            if col:
                col[-1].set_xlabel("time t (s)")
        rot = {n: r for n, r in _rotational(data).items() if r}
        note = "; ".join(f"{n}: {', '.join(r)}" for n, r in rot.items())
        note = f"rotational task coordinates ({note}) are not logged" if note else ""
        _title(fig, "Cartesian trajectories X_d, X_c, X", "paper Figs. 7 and 10", data)
        first = next(ax for ax in grid.ravel() if ax.axison)
        if note:
            first.set_title(note, loc="left", fontsize=7, color="0.3")
        fig.legend(
            *first.get_legend_handles_labels(),
            loc="outside lower center",
            ncols=3,
            frameon=False,
        )
        save(fig, "cartesian")

        # Fig. 8: measured (and true) force against F_r, with the settling band
        fig, axes = plt.subplots(
            len(names),
            1,
            figsize=(WIDTH_IN, 1.8 * len(names) + 0.9),
            sharex=True,
            squeeze=False,
            layout="constrained",
        )
        for i, name in enumerate(names):
            ax = axes[i, 0]
            fr = data.force_ref[:, i]
            ax.fill_between(
                t, fr * (1 - BAND), fr * (1 + BAND), color="0.85", lw=0, label="F_r ± 5 %"
            )
            ax.plot(t, fr, "k--", lw=0.9, label="F_r reference")
            if np.isfinite(data.force_true[:, i]).any():
                ax.plot(
                    t,
                    data.force_true[:, i],
                    color=_light(color[name], 0.45),
                    lw=0.8,
                    label="F true (simulation)",
                )
            ax.plot(t, data.force[:, i], color=color[name], lw=1.0, label="F measured")
            ax.set_ylabel(f"{name} force (N)")
        finish(list(axes[:, 0]))
        _title(fig, "Force regulation", "paper Fig. 8", data)
        fig.legend(
            *axes[0, 0].get_legend_handles_labels(),
            loc="outside lower center",
            ncols=4,
            frameon=False,
        )
        save(fig, "forces")

        # Figs. 9/12: X_r of each robot, and the separation H against the width W
        has_h = _has_separation(data)
        rows = 2 if has_h else 1
        fig, axes = plt.subplots(
            rows, 1, figsize=(WIDTH_IN, 1.9 * rows + 0.6), sharex=True, squeeze=False
        )
        for i, name in enumerate(names):
            axes[0, 0].plot(t, data.x_r[:, i] * 1e3, color=color[name], lw=1.0, label=name)
        axes[0, 0].set_ylabel("offset X_r (mm)")
        axes[0, 0].legend(loc="best", frameon=False)
        if has_h:
            ax = axes[1, 0]
            ax.plot(t, data.separation * 1e3, color="#3caa5a", lw=1.0, label="H separation")
            if data.width_m is not None:
                ax.axhline(data.width_m * 1e3, color="k", ls="--", lw=0.9, label="W object width")
            ax.set_ylabel("H, W (mm)")
            ax.legend(loc="best", frameon=False)
        finish(list(axes[:, 0]))
        _title(fig, "Optimal reference trajectories X_r and grasp", "paper Figs. 9 and 12", data)
        save(fig, "offsets_separation")

        # Fig. 11: force tracking errors
        fig, ax = plt.subplots(figsize=(WIDTH_IN, 2.6), layout="constrained")
        for i, name in enumerate(names):
            ax.plot(t, data.error[:, i], color=color[name], lw=1.0, label=name)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_ylabel("E = F_r - F (N)")
        ax.legend(loc="best", frameon=False)
        finish([ax])
        _title(fig, "Force tracking errors", "paper Fig. 11", data)
        save(fig, "errors")

        # the object: slip along gravity and motion along the grasp axis
        fig, ax = plt.subplots(figsize=(WIDTH_IN, 2.6), layout="constrained")
        if not _object_motion(ax, t, data, ("slip along gravity", "along the grasp axis")):
            ax.text(
                0.5,
                0.5,
                "the object is not observed (hardware)",
                ha="center",
                transform=ax.transAxes,
            )
        ax.set_ylabel("object motion (mm)")
        finish([ax])
        _title(fig, "Object motion", "no paper figure: slip check", data)
        save(fig, "object")

        save(summary_figure(data, metrics, marks, color), "summary")
        for stem, fig in (
            ("object_pose", object_pose_figure(data, marks)),
            ("friction_cone", friction_cone_figure(data, marks, color)),
        ):
            if fig is not None:  # only when the log carries the orientation / contacts
                save(fig, stem)
    return figs


def _metrics_text(metrics: RunMetrics | None) -> str:
    if metrics is None:
        return ""

    def s(v: float | None) -> str:
        return "never" if v is None else f"{v:.2f} s"

    lines = []
    for f in metrics.forces:
        lines.append(
            f"{f.robot}: settles {s(f.settling_time_s)}, steady error {f.steady_state_error_n:+.4f}"
            f" N, peak {f.peak_force_n:.2f} N"
        )
    held = "held" if metrics.grasp_held else "NOT held"
    slip = "" if metrics.slip_m != metrics.slip_m else f", slip {metrics.slip_m * 1e3:.2f} mm"
    lines.append(f"grasp {held}{slip}")
    return "\n".join(lines)


def summary_figure(
    data: LogData, metrics: RunMetrics | None, marks: list[Marker], color: dict
) -> Any:
    """One page: forces, the grasp-axis trajectories, X_r, H vs W, errors, and the metrics."""
    import matplotlib.pyplot as plt

    t = data.t_s
    names = data.robot_names
    fig, axes = plt.subplots(
        3, 2, figsize=(WIDTH_IN * 1.45, 8.2), sharex=True, layout="constrained"
    )
    ax = axes[0, 0]
    for i, n in enumerate(names):
        ax.plot(t, data.force[:, i], color=color[n], lw=1.0, label=f"F {n}")
    ax.plot(t, data.force_ref[:, 0], "k--", lw=0.9, label="F_r")
    ax.set_ylabel("force (N)")
    ax.set_title("force regulation (Fig. 8)", loc="left")
    ax.legend(loc="lower right", frameon=False, ncols=3)
    ax = axes[0, 1]
    for i, n in enumerate(names):
        ax.plot(t, data.x_c[:, i, 0] * 1e3, color=_light(color[n]), lw=3.0)
        ax.plot(t, data.x[:, i, 0] * 1e3, color=color[n], lw=1.0, label=f"X {n}")
        ax.plot(t, data.x_d[:, i, 0] * 1e3, "k", lw=0.8, ls=(0, (4, 2)))
    ax.plot([], [], color="0.7", lw=3.0, label="X_c (wide)")
    ax.plot([], [], "k", lw=0.8, ls=(0, (4, 2)), label="X_d")
    ax.set_ylabel("x, grasp axis (mm)")
    ax.set_title("Cartesian trajectories (Figs. 7, 10)", loc="left")
    ax.legend(loc="best", frameon=False, ncols=2)
    ax = axes[1, 0]
    for i, n in enumerate(names):
        ax.plot(t, data.x_r[:, i] * 1e3, color=color[n], lw=1.0, label=n)
    ax.set_ylabel("X_r (mm)")
    ax.set_title("optimal reference X_r (Figs. 9, 12)", loc="left")
    ax.legend(loc="best", frameon=False)
    ax = axes[1, 1]
    if not _has_separation(data):
        ax.text(
            0.5,
            0.5,
            "no opposing pair of fingers:\nH is not defined",
            ha="center",
            va="center",
            transform=ax.transAxes,
            color="0.4",
        )
    else:
        ax.plot(t, data.separation * 1e3, color="#3caa5a", lw=1.0, label="H")
        if data.width_m is not None:
            ax.axhline(data.width_m * 1e3, color="k", ls="--", lw=0.9, label="W")
        ax.legend(loc="best", frameon=False)
    ax.set_ylabel("H, W (mm)")
    ax.set_title("separation against width (Figs. 9, 12)", loc="left")
    ax = axes[2, 0]
    for i, n in enumerate(names):
        ax.plot(t, data.error[:, i], color=color[n], lw=1.0, label=n)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_ylabel("E = F_r - F (N)")
    ax.set_title("force tracking errors (Fig. 11)", loc="left")
    ax = axes[2, 1]
    _object_motion(ax, t, data, ("slip", ""))
    ax.set_ylabel("object (mm)")
    ax.set_title("object motion", loc="left")
    for k, ax in enumerate(axes.ravel()):
        _mark(ax, marks, labels=k < 2)
        ax.set_xlim(t[0], t[-1])
    for ax in axes[-1]:
        ax.set_xlabel("time t (s)")
    _title(fig, "Summary", "paper Figs. 7-12", data)
    text = _metrics_text(metrics)
    if text:
        fig.supxlabel(text, fontsize=7.5, family="monospace", ha="left", x=0.01)
    return fig


def object_pose_figure(data: LogData, marks: list[Marker]) -> Any:
    """The object's tilt from its start and its roll, pitch, yaw (deg), from /object/pose
    (None when the log has no orientation)."""
    if data.object_quat is None or not data.count or not np.isfinite(data.object_quat).all():
        return None
    import matplotlib.pyplot as plt

    t, q = data.t_s, data.object_quat
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    pitch = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0)))
    yaw = np.degrees(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    fig, ax = plt.subplots(figsize=(WIDTH_IN, 2.6), layout="constrained")
    ax.plot(t, tilt_deg(q), color="0.1", lw=1.2, label="whole rotation from the start")
    for values, label, style in ((roll, "roll", ":"), (pitch, "pitch", "--"), (yaw, "yaw", "-.")):
        ax.plot(t, values - values[0], lw=0.9, ls=style, label=label)
    ax.legend(loc="best", frameon=False)
    ax.set_ylabel("object rotation (deg)")
    _mark(ax, marks, labels=True)
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("time t (s)")
    _title(fig, "Object orientation", "no paper figure: the block's tilt", data)
    return fig


def friction_cone_figure(data: LogData, marks: list[Marker], color: dict[str, str]) -> Any:
    """|f_t| / (mu f_n) of each true contact, 1 = the cone's edge (None when the log carries
    no contact forces)."""
    friction = friction_of(data)
    frac = cone_fraction(data, friction) if friction else None
    if frac is None:
        return None
    import matplotlib.pyplot as plt

    t = data.t_s
    fig, ax = plt.subplots(figsize=(WIDTH_IN, 2.6), layout="constrained")
    for i, name in enumerate(data.robot_names):
        ax.plot(t, frac[:, i], lw=0.9, color=color[name], label=name)
    ax.axhline(1.0, color="tab:red", ls="--", lw=1, label="cone edge (the contact slides)")
    ax.set_ylim(0, 1.1)
    ax.set_ylabel(f"|f_t| / (mu f_n), mu = {friction:g}")
    ax.legend(loc="best", frameon=False)
    _mark(ax, marks, labels=True)
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("time t (s)")
    _title(fig, "Friction cone used", "no paper figure: the grasp's friction margin", data)
    return fig


def log_claims(data: LogData) -> list[ClaimResult]:
    """The claims the logged experiment declared (its `expect:`), judged on the log alone."""
    expect = ExpectConfig.model_validate(data.experiment.get("expect") or {})
    if not expect.any:
        return []
    from coopgrasp.control.bounds import experiment_time_constant

    tau = experiment_time_constant(data.experiment) if data.experiment else None
    return check_claims(
        expect, data, data.events, data.width_m, friction=friction_of(data), tau=tau
    )


def friction_of(data: LogData) -> float | None:
    """The logged experiment's object friction coefficient mu (None if not given)."""
    obj = data.experiment.get("object") or {}
    return obj.get("friction")


def write_report(data: LogData, out: Path) -> tuple[RunMetrics, list[Path], list[ClaimResult]]:
    """metrics.json, claims.json and figures for one log, into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    from coopgrasp.analysis.metrics import grasp_axis

    robots = (data.experiment or {}).get("robots") or {}
    approaches = [r["approach_axis"] for r in robots.values() if "approach_axis" in r]
    axis = grasp_axis(approaches) if len(approaches) == len(robots) else None
    metrics = compute_metrics(data, data.events, data.width_m, axis)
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
    dt_s = float(np.median(np.diff(data.t_ns))) / 1e9 if data.count > 1 else 1e-3
    doc = rounded(doc, dt_s)
    (out / "metrics.json").write_text(json.dumps(doc, indent=2, default=float))
    return metrics, figures(data, out, metrics), claims
