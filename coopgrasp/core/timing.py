"""Loop timing statistics: achieved rate, period jitter, lateness and overruns of a run."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class LoopTiming:
    """How well the loop kept its deadlines (times in ms)."""

    target_hz: float  # the experiment's rate
    achieved_hz: float  # ticks per second of wall time
    period_p50_ms: float  # tick start to tick start
    period_p99_ms: float
    period_max_ms: float
    jitter_p50_ms: float  # |period - nominal period|
    jitter_p99_ms: float
    jitter_max_ms: float
    busy_p50_ms: float  # the work of a tick (sense, control, actuate, record)
    busy_p99_ms: float
    overruns: int  # ticks whose work ran past the next deadline
    max_consecutive_overruns: int  # ... in a row
    skipped_periods: int = 0  # periods without a tick (missed, not made up: WallClock)
    skipped_pct: float = 0.0  # ... in % of the periods the run spanned

    def as_dict(self) -> dict[str, float | int]:
        """The fields by name."""
        return asdict(self)

    def line(self) -> str:
        """One line for the run summary."""
        return (
            f"loop {self.achieved_hz:.1f} Hz of {self.target_hz:g} Hz: period p50 "
            f"{self.period_p50_ms:.3f} ms, jitter p99 {self.jitter_p99_ms:.3f} ms, max "
            f"{self.jitter_max_ms:.3f} ms; work p50 {self.busy_p50_ms:.3f} ms; "
            f"{self.overruns} overruns (at most {self.max_consecutive_overruns} in a row); "
            f"{self.skipped_periods} periods skipped ({self.skipped_pct:.2f} %)"
        )


def loop_timing(
    wall_ns: np.ndarray,
    busy_ns: np.ndarray,
    rate_hz: float,
    t_ns: np.ndarray | None = None,
) -> LoopTiming | None:
    """Statistics of ticks that started at wall_ns (ns from the loop's start) and worked
    busy_ns each, due at t_ns (their periods' deadlines, ns from the start; None: tick k at k
    periods, no period skipped); None for fewer than two ticks.

    A period's jitter is how far it is from its schedule: |start-to-start - deadline-to-
    deadline|, so the gap of a skipped period is not jitter (it is counted in
    `skipped_periods`)."""
    n = len(wall_ns)
    if n < 2:
        return None
    period_ns = 1e9 / rate_hz
    due = np.arange(n) * period_ns if t_ns is None else t_ns.astype(np.float64)
    periods = np.diff(wall_ns.astype(np.float64))
    scheduled = np.diff(due)
    jitter = np.abs(periods - scheduled)
    slots = np.rint(scheduled / period_ns)
    skipped = int((slots - 1).clip(min=0).sum())
    # tick k overran when its work ended after the next period's deadline
    over = (wall_ns + busy_ns) > due + period_ns
    longest = run = 0
    for flag in over.tolist():
        run = run + 1 if flag else 0
        longest = max(longest, run)
    span_s = (wall_ns[-1] - wall_ns[0]) * 1e-9
    ms = 1e-6
    p = np.percentile
    return LoopTiming(
        target_hz=float(rate_hz),
        achieved_hz=float((n - 1) / span_s) if span_s > 0 else float("nan"),
        period_p50_ms=float(p(periods, 50) * ms),
        period_p99_ms=float(p(periods, 99) * ms),
        period_max_ms=float(periods.max() * ms),
        jitter_p50_ms=float(p(jitter, 50) * ms),
        jitter_p99_ms=float(p(jitter, 99) * ms),
        jitter_max_ms=float(jitter.max() * ms),
        busy_p50_ms=float(p(busy_ns, 50) * ms),
        busy_p99_ms=float(p(busy_ns, 99) * ms),
        overruns=int(over.sum()),
        max_consecutive_overruns=int(longest),
        skipped_periods=skipped,
        skipped_pct=float(100.0 * skipped / (skipped + n - 1)),
    )
