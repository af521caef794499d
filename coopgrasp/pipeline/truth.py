"""What simulation knows and hardware does not: the true contact force, checked every tick.

Never a substitute for the supervisor (control/safety.py), which acts on measured data alone as
it must on hardware; this is the verdict on whether it did its job:

- `truth.force_limit` (level 2): a robot's true contact force went above its `max_force_n`.
  The run fails (`coopgrasp run` exits 1) whatever the supervisor did.
- `grasp.lost` (level 1): once the grasp exists (every finger's true force above twice
  `grasp_lost_force_n` at once) and holds the object (from the support's withdrawal, where the
  experiment has one), a finger's true force stayed below `grasp_lost_force_n` for
  `grasp_lost_s`; the experiment's claims judge it. Not raised once a SAFE_STOP releases the
  grip on purpose.
"""

from __future__ import annotations

from coopgrasp.config.schema import TruthConfig
from coopgrasp.core.records import EventRecord, RobotReading


class TruthCheck:
    """Per-robot truth state over live readings; `check(t)` once per tick after the robots."""

    def __init__(
        self,
        config: TruthConfig,
        names: list[str],
        readings: list[RobotReading],
        max_force_n: list[float],
    ) -> None:
        self.names = names
        self.readings = readings  # live views, updated in place by the backend
        self.max_force_n = max_force_n
        self.lost_n = config.grasp_lost_force_n
        self.contact_n = 2.0 * config.grasp_lost_force_n
        self.lost_s = config.grasp_lost_s
        n = len(names)
        self.over = [False] * n  # a force-limit excursion in progress (logged at its start)
        self.touched = [False] * n  # has had a contact since the last loss
        self.low_since: list[float | None] = [None] * n
        self.events: list[EventRecord] = []
        self.failures: list[str] = []  # one sentence per force-limit excursion
        # the grasp can be lost only while it holds the object: from the start, or, where a
        # support carries the object first, from its withdrawal (a bounce off a supported
        # block is no loss); see `hold`
        self.holding = True
        # ... and once it exists: every finger touching at once (as analysis/grasp.py counts
        # it); one finger pushing a free object to the other before that is acquisition
        self.grasped = False

    def hold(self, holding: bool) -> None:
        """Whether the grasp alone holds the object now (False while a support carries it)."""
        self.holding = holding
        if not holding:
            self.low_since = [None] * len(self.low_since)

    def check(self, t_s: float, stopped: bool) -> None:
        """Judge this tick's true forces (`stopped`: a SAFE_STOP is releasing the grip)."""
        if not self.grasped:
            self.grasped = all(r.force_true_n > self.contact_n for r in self.readings)
        for i, r in enumerate(self.readings):
            f = r.force_true_n
            limit = self.max_force_n[i]
            if f > limit:
                if not self.over[i]:
                    self.over[i] = True
                    self._force_limit(i, t_s, f, limit)
            elif self.over[i]:
                self.over[i] = False
            if f > self.contact_n:
                self.touched[i] = True
                self.low_since[i] = None
            elif (
                f < self.lost_n
                and self.touched[i]
                and self.grasped
                and self.holding
                and not stopped
            ):
                since = self.low_since[i]
                if since is None:
                    self.low_since[i] = t_s
                elif t_s - since >= self.lost_s - 1e-12:
                    self.touched[i] = False
                    self.low_since[i] = None
                    self.events.append(
                        EventRecord(
                            t_s,
                            "grasp.lost",
                            1,
                            {
                                "robot": self.names[i],
                                "since_s": f"{since:.6g}",
                                "message": f"{self.names[i]}: the true contact force stayed "
                                f"below {self.lost_n:g} N for {self.lost_s:g} s after contact",
                            },
                        )
                    )

    def _force_limit(self, i: int, t_s: float, f: float, limit: float) -> None:
        message = (
            f"{self.names[i]}: the true contact force reached {f:.4g} N, above max_force_n "
            f"{limit:g} N (simulation truth: the supervisor did not prevent it)"
        )
        self.failures.append(f"t = {t_s:.3f} s: {message}")
        self.events.append(
            EventRecord(
                t_s,
                "truth.force_limit",
                2,
                {
                    "robot": self.names[i],
                    "value": f"{f:.6g}",
                    "limit": f"{limit:.6g}",
                    "message": message,
                },
            )
        )
