"""The one-screen summary printed at the end of `coopgrasp run` and by `coopgrasp report`."""

from __future__ import annotations

import math
from typing import Any

from coopgrasp.analysis.claims import ClaimResult, check_claims
from coopgrasp.analysis.contacts import ConeUsage, cone_usage
from coopgrasp.analysis.digest import Digest
from coopgrasp.analysis.metrics import RunMetrics, compute_metrics
from coopgrasp.control.bounds import TimeConstant, experiment_time_constant
from coopgrasp.core.protocols import LinkDiagnostics


def axis_of(experiment: Any) -> Any:
    """The grasp axis of a loaded experiment model (metrics.grasp_axis of its approaches)."""
    from coopgrasp.analysis.metrics import grasp_axis

    return grasp_axis([e.approach_axis for e in experiment.robots.values()])


def time_constant_of(experiment: Any) -> TimeConstant | None:
    """The claims' tau of a loaded experiment model (control.bounds), None if it claims
    nothing in time constants (no need to compute it then)."""
    e = experiment.expect
    wanted = any(
        c is not None and c.within_time_constants is not None for c in (e.settling, e.recovery)
    )
    return experiment_time_constant(experiment.model_dump(mode="json")) if wanted else None


def digest_for(runtime: Any) -> Digest | None:
    """The digest a run with a ring History needs (None: its History keeps every tick); pass
    its `rows` to pipeline.runner.run and it to the functions below."""
    return new_digest(runtime) if runtime.history.ring else None


def new_digest(runtime: Any) -> Digest:
    """A digest of the built run `runtime`, whatever its History (tests compare a whole
    History's arrays with it)."""
    exp = runtime.experiment
    return Digest(
        list(runtime.history.robot_names),
        runtime.grasp_width_m,
        exp.expect,
        exp.object.friction,
        exp.rate_hz,
        runtime.clock.wall,
        time_constant_of(exp),
        axis_of(exp),
    )


def _whole(runtime: Any, digest: Digest | None) -> None:
    if digest is None and runtime.history.ring:
        raise ValueError("a ring History keeps its last ticks only: give the run's Digest")


def run_metrics(runtime: Any, result: Any, digest: Digest | None = None) -> RunMetrics | None:
    """Metrics of a finished (or cut-short) run (from `digest` where the History is a ring)."""
    if runtime.history.count == 0:
        return None
    _whole(runtime, digest)
    if digest is not None:
        return digest.metrics()
    return compute_metrics(
        runtime.history, result.events, runtime.grasp_width_m, axis_of(runtime.experiment)
    )


def run_claims(runtime: Any, result: Any, digest: Digest | None = None) -> list[ClaimResult]:
    """The experiment's declared claims judged on a finished (or cut-short) run."""
    exp = runtime.experiment
    if not exp.expect.any:
        return []
    _whole(runtime, digest)
    if digest is not None:
        return digest.claims()
    return check_claims(
        exp.expect,
        runtime.history,
        result.events,
        runtime.grasp_width_m,
        friction=exp.object.friction,
        tau=time_constant_of(exp),
    )


def print_claims(console: Any, claims: list[ClaimResult]) -> None:
    """One line per claim: pass/fail and its figure."""
    if not claims:
        return
    met = sum(c.passed is True for c in claims)
    skipped = sum(c.passed is None for c in claims)
    note = f" ({skipped} not judged: each says why)" if skipped else ""
    console.print(f"claims: {met} of {len(claims)} met{note}")
    for c in claims:
        mark = {True: "[green]pass[/]", False: "[red]FAIL[/]", None: "[yellow]skip[/]"}[c.passed]
        console.print(f"  {mark} {c.name}: {c.figure}", highlight=False, soft_wrap=True)


def print_phrases(console: Any, phrases: list[str], sep: str = ", ") -> None:
    """Print phrases joined by `sep`, wrapping only between phrases (never inside "50.0 mm"),
    continuation lines indented; markup in a phrase is not counted in its width."""
    from rich.text import Text

    width = max(console.width, 40)
    lines: list[str] = []
    for k, phrase in enumerate(phrases):
        piece = phrase + (sep if k < len(phrases) - 1 else "")
        if lines and len(Text.from_markup(lines[-1] + piece.rstrip())) <= width:
            lines[-1] += piece
        else:
            lines.append(("  " if lines else "") + piece)
    for line in lines:
        console.print(line.rstrip(), soft_wrap=True)


def _fmt(v: float | None, unit: str, scale: float = 1.0, digits: int = 3) -> str:
    return "never" if v is None else f"{v * scale:.{digits}f} {unit}"


def print_metrics(console: Any, metrics: RunMetrics) -> None:
    """Per-robot force metrics (one column per robot) and the grasp as a whole."""
    from rich.table import Table

    table = Table(show_edge=False, box=None, padding=(0, 2))
    table.add_column("")
    for m in metrics.forces:
        table.add_column(m.robot, justify="right")
    rows = [
        ("F_r", lambda m: _fmt(m.force_ref_n, "N", digits=2)),
        ("first contact", lambda m: _fmt(m.first_contact_s, "s", digits=2)),
        ("settling (±5 %)", lambda m: _fmt(m.settling_time_s, "s", digits=2)),
        (
            "overshoot",
            lambda m: (
                "- (F_r = 0)" if m.overshoot_percent is None else f"{m.overshoot_percent:.0f} %"
            ),
        ),
        ("steady error", lambda m: _fmt(m.steady_state_error_n, "N", digits=4)),
        ("steady RMS", lambda m: _fmt(m.steady_state_rms_n, "N", digits=4)),
        ("peak force", lambda m: _fmt(m.peak_force_n, "N", digits=2)),
        (
            "final force (true)",
            lambda m: (
                f"{m.final_force_n:.3f} ({m.final_true_force_n:.3f}) N"
                if math.isfinite(m.final_true_force_n)
                else f"{m.final_force_n:.3f} N"
            ),
        ),
        (
            "recovery after push",
            lambda m: ", ".join(_fmt(r, "s", digits=2) for r in m.recovery_s) or "-",
        ),
    ]
    for label, cell in rows:
        table.add_row(label, *(cell(m) for m in metrics.forces))
    console.print(table)
    if metrics.final_separation_m is not None:
        print_phrases(
            console,
            [
                f"separation H: final {_fmt(metrics.final_separation_m, 'mm', 1e3, 2)}",
                f"min {_fmt(metrics.min_separation_m, 'mm', 1e3, 2)}",
                f"max while holding {_fmt(metrics.max_separation_in_hold_m, 'mm', 1e3, 2)}",
                f"W {_fmt(metrics.width_m, 'mm', 1e3, 1)}",
            ],
        )
    if metrics.stopped_s is not None:
        console.print(f"(judged by the run before its safe stop at t = {metrics.stopped_s:.3f} s)")
    held = "[green]held[/]" if metrics.grasp_held else "[red]NOT held[/]"
    if not metrics.grasp_held:
        held += f" (lost at {metrics.grasp_lost_s:.3f} s: {metrics.grasp_lost_reason})"
    if metrics.slip_m != metrics.slip_m:  # NaN: the object is not observed (hardware)
        console.print(f"grasp {held} (by contact: the object itself is not observed)")
        return
    tilt = []
    if metrics.max_tilt_deg is not None:
        what = "grasp axis" if metrics.max_spin_deg is not None else "object"
        tilt.append(f"{what} tilted up to {metrics.max_tilt_deg:.2f} deg")
    if metrics.max_spin_deg is not None:
        tilt.append(f"spun about it up to {metrics.max_spin_deg:.2f} deg")
    print_phrases(
        console,
        [
            f"grasp {held}: slip {metrics.slip_m * 1e3:.2f} mm",
            f"object moved {metrics.object_displacement_m * 1e3:.2f} mm",
            *tilt,
        ],
    )


def print_cone_usage(console: Any, usage: list[ConeUsage] | None) -> None:
    """Each contact's worst use of its friction cone while holding."""
    if not usage:
        return
    parts = [
        f"{u.robot} {u.max_fraction * 100:.0f} % at {u.at_s:.2f} s"
        if u.max_fraction is not None
        else f"{u.robot} no contact"
        for u in usage
    ]
    print_phrases(console, [f"friction cone used while holding (max): {parts[0]}", *parts[1:]])


def print_summary(
    console: Any,
    runtime: Any,
    result: Any,
    metrics: RunMetrics | None,
    claims: list[ClaimResult] | None = None,
    digest: Digest | None = None,
) -> None:
    """Status, speed, metrics, the claims and the log path of a run (`digest`: a ring
    History's, see run_metrics)."""
    exp = runtime.experiment
    print_phrases(
        console,
        [
            f"[bold]{exp.name}[/]: {result.status} - {result.sim_s:.2f} s simulated "
            f"in {result.wall_s:.2f} s ({result.real_time_factor:.1f}x real time)",
            f"{len(result.events)} events",
        ],
    )
    if metrics is not None:
        print_metrics(console, metrics)
        usage = (
            digest.cone_usage()
            if digest is not None
            else cone_usage(runtime.history, result.events, exp.object.friction)
        )
        print_cone_usage(console, usage)
    print_claims(console, claims or [])
    for e in result.events:
        if e.level >= 2:
            console.print(f"[red]t = {e.t_s:.3f} s: {e.name}[/] {e.values.get('message', '')}")
        elif e.name in ("contact.unsensed", "contact.robots", "contact.self"):  # unsensed
            console.print(f"[yellow]t = {e.t_s:.3f} s: {e.name}[/] {e.values.get('message', '')}")
    counts = runtime.supervisor.counts
    if counts:
        items = [f"{k} x{v}" for k, v in sorted(counts.items())]
        print_phrases(console, [f"safety: {items[0]}", *items[1:]])
    if runtime.clock.wall:
        from coopgrasp.core.timing import loop_timing

        h = runtime.history
        if digest is not None:
            timing = digest.loop_timing()
        else:
            c = h.count
            timing = loop_timing(h.wall_ns[:c], h.busy_ns[:c], exp.rate_hz, h.t_ns[:c])
        if timing is not None:
            console.print(timing.line())
    links = runtime.backend.link_stats() if isinstance(runtime.backend, LinkDiagnostics) else []
    for link in links:
        console.print(
            f"link {link['port']}: {link['states']} states, {link['commands']} commands, "
            f"{link['crc_errors']} CRC errors, {link['rejected']} rejected, "
            f"{link['sequence_gaps']} missing"
        )
    if result.log_path is not None:
        console.print(f"log: {result.log_path}")
