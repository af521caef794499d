"""What every physics backend checks first: the control period in whole physics steps."""

from __future__ import annotations

from coopgrasp.config.components import MAX_STEPS_PER_TICK
from coopgrasp.core.errors import BuildError


def steps_per_tick(dt_s: float, time_step_s: float) -> int:
    """Physics steps per control period; a BuildError at `backend.time_step_s` if the period is
    not a whole number of them (s, s)."""
    steps = dt_s / time_step_s
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise BuildError(
            ("backend", "time_step_s"),
            f"the control period {dt_s:g} s must be a whole number of physics steps "
            f"of {time_step_s:g} s",
        )
    if round(steps) > MAX_STEPS_PER_TICK:  # config built in Python, not loaded from a file
        raise BuildError(
            ("backend", "time_step_s"),
            f"time_step_s {time_step_s:g} s is {steps:.4g} physics steps per control tick of "
            f"{dt_s:g} s; at most {MAX_STEPS_PER_TICK} are allowed",
        )
    return int(round(steps))
