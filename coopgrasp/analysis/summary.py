"""The one-screen summary printed at the end of `coopgrasp run`."""

from __future__ import annotations

from typing import Any

from coopgrasp.analysis.metrics import RunMetrics, compute_metrics
from coopgrasp.pipeline.build import Runtime
from coopgrasp.pipeline.runner import RunResult


def run_metrics(runtime: Runtime, result: RunResult) -> RunMetrics | None:
    """Metrics of a finished (or cut-short) run; settling is judged before the first push."""
    h = runtime.history
    n = h.count
    if n == 0:
        return None
    pushes = [e.t_s for e in result.events if e.name == "push_object.start"]
    return compute_metrics(
        h.t_s,
        h.robot_names,
        h.force[:n],
        h.force_ref[:n],
        h.separation[:n] if runtime.grasp_width_m is not None else None,
        runtime.grasp_width_m,
        h.object[:n],
        settle_until_s=min(pushes) if pushes else None,
    )


def _fmt(v: float | None, unit: str, scale: float = 1.0, digits: int = 3) -> str:
    return "never" if v is None else f"{v * scale:.{digits}f} {unit}"


def print_summary(
    console: Any, runtime: Runtime, result: RunResult, metrics: RunMetrics | None
) -> None:
    """Print status, speed, per-robot force metrics and the grasp geometry."""
    from rich.table import Table

    exp = runtime.experiment
    console.print(
        f"[bold]{exp.name}[/]: {result.status} - {result.sim_s:.2f} s simulated in "
        f"{result.wall_s:.2f} s ({result.real_time_factor:.1f}x real time), "
        f"{len(result.events)} events"
    )
    if metrics is not None:
        table = Table(show_edge=False)
        for col in (
            "robot",
            "F_r",
            "settling (±5 %)",
            "steady error",
            "steady RMS",
            "peak F",
            "final F",
        ):
            table.add_column(col, justify="right")
        for m in metrics.forces:
            table.add_row(
                m.robot,
                _fmt(m.force_ref_n, "N"),
                _fmt(m.settling_time_s, "s", digits=2),
                _fmt(m.steady_state_error_n, "N", digits=4),
                _fmt(m.steady_state_rms_n, "N", digits=4),
                _fmt(m.peak_force_n, "N"),
                _fmt(m.final_force_n, "N", digits=4),
            )
        console.print(table)
        if metrics.final_separation_m is not None:
            console.print(
                f"separation H: final {_fmt(metrics.final_separation_m, 'mm', 1e3, 2)}, "
                f"min in contact {_fmt(metrics.min_separation_m, 'mm', 1e3, 2)}, "
                f"object width W {_fmt(metrics.width_m, 'mm', 1e3, 1)}; "
                f"object moved {_fmt(metrics.object_displacement_m, 'mm', 1e3, 2)}"
            )
    if result.log_path is not None:
        console.print(f"log: {result.log_path}")
