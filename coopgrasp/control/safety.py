"""The safety supervisor: the same in simulation and on hardware, run every tick per robot.

Pure checks (`check_force`, `limit_command`, `check_joints`, `stop_command`) decide; the
`Supervisor` shell keeps the few states they need (the latch, timers, last command) and turns
decisions into events. Actions, in rising order:

- CLAMP: a command is cut to its limit (X_r offset, X_c step, workspace box); logged.
- HOLD: the last safe command is kept (a stale force sample, an unreachable IK target) for at
  most its timeout; logged.
- SAFE_STOP: latched until the run ends: the commanded position is the measured one at the
  stop, backed off along the approach over `stop_ramp_s` so the grip force ramps to zero; the
  run then ends and its log is finalised.

NaN or inf anywhere is never read as zero: it is a SAFE_STOP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from coopgrasp.config.schema import SafetyConfig
from coopgrasp.pipeline.events import EventRecord


class Action(IntEnum):
    """What the supervisor did, in rising severity."""

    OK = 0
    CLAMP = 1
    HOLD = 2
    SAFE_STOP = 3


@dataclass(frozen=True)
class Decision:
    """One check's outcome: an action with the code, value and limit that caused it."""

    action: Action
    code: str = ""
    value: float = math.nan
    limit: float = math.nan
    detail: str = ""  # a sentence for the user, when code, value and limit do not say enough


OK = Decision(Action.OK)


def check_force(lim: SafetyConfig, force_n: float, age_s: float, range_n: float) -> Decision:
    """Is this force sample usable? (N, s since the last fresh sample, the sensor's range)."""
    if not math.isfinite(force_n):
        return Decision(Action.SAFE_STOP, "force.not_finite", force_n, 0.0)
    if force_n >= lim.saturation_fraction * range_n:  # the reading no longer means anything
        return Decision(
            Action.SAFE_STOP, "force.saturated", force_n, lim.saturation_fraction * range_n
        )
    if force_n > lim.max_force_n:
        return Decision(Action.SAFE_STOP, "force.over_limit", force_n, lim.max_force_n)
    if age_s > lim.sensor_timeout_s:
        return Decision(Action.SAFE_STOP, "sensor.stale", age_s, lim.sensor_timeout_s)
    if age_s > 0.0:
        return Decision(Action.HOLD, "sensor.stale", age_s, lim.sensor_timeout_s)
    return OK


def limit_command(
    lim: SafetyConfig, x_c: np.ndarray, previous: np.ndarray
) -> tuple[np.ndarray, Decision]:
    """X_c (world, m) cut to the step limit and the workspace box; NaN is a SAFE_STOP.

    Scalar math on purpose: on 3-vectors, numpy's per-call overhead is most of the cost.
    """
    x, y, z = x_c.tolist()
    px, py, pz = previous.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return previous.copy(), Decision(Action.SAFE_STOP, "command.not_finite", math.nan, 0.0)
    dx, dy, dz = x - px, y - py, z - pz
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    decision = OK
    if norm > lim.max_step_m:
        k = lim.max_step_m / norm
        x, y, z = px + dx * k, py + dy * k, pz + dz * k
        decision = Decision(Action.CLAMP, "command.step", norm, lim.max_step_m)
    if lim.workspace_min_m is not None:
        (lx, ly, lz), (hx, hy, hz) = lim.workspace_min_m, lim.workspace_max_m
        bx, by, bz = min(max(x, lx), hx), min(max(y, ly), hy), min(max(z, lz), hz)
        if (bx, by, bz) != (x, y, z):
            moved = max(abs(bx - x), abs(by - y), abs(bz - z))
            decision = Decision(Action.CLAMP, "command.workspace", moved, 0.0)
            x, y, z = bx, by, bz
    if decision is OK:
        return x_c, OK
    return np.array([x, y, z]), decision


def check_joints(
    lim: SafetyConfig,
    q: np.ndarray,
    dq: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity: np.ndarray,
) -> Decision:
    """Measured joints within their limits? (rad, rad/s; URDF limits of the actuated joints)."""
    if q.size == 0:
        return OK
    margin = lim.joint_margin_rad
    scale = lim.max_joint_velocity_fraction
    for i, (qi, vi, lo, hi, vmax) in enumerate(
        zip(q.tolist(), dq.tolist(), lower.tolist(), upper.tolist(), velocity.tolist(), strict=True)
    ):
        # one chained comparison per limit: False for NaN as well, so a healthy joint costs
        # two comparisons and only a failing one is told apart
        if lo + margin <= qi <= hi - margin and -scale * vmax <= vi <= scale * vmax:
            continue
        if not (math.isfinite(qi) and math.isfinite(vi)):
            return Decision(Action.SAFE_STOP, "joint.not_finite", math.nan, 0.0)
        if qi < lo + margin or qi > hi - margin:
            return Decision(Action.SAFE_STOP, f"joint.position[{i}]", qi, hi if qi > 0 else lo)
        return Decision(Action.SAFE_STOP, f"joint.velocity[{i}]", vi, scale * vmax)
    return OK


def stop_command(
    lim: SafetyConfig, x_stop: np.ndarray, approach: np.ndarray, elapsed_s: float
) -> np.ndarray:
    """The SAFE_STOP command: from where the finger was, back off along the approach (m)."""
    ramp = min(1.0, max(0.0, elapsed_s / lim.stop_ramp_s))
    return x_stop - approach * (lim.stop_retreat_m * ramp)


@dataclass
class _RobotState:
    limits: SafetyConfig
    approach: np.ndarray
    range_n: float
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    previous: np.ndarray  # last X_c sent
    active: dict[str, bool] = field(default_factory=dict)  # "ACTION:code" conditions in force
    unreachable_since: float | None = None


class Supervisor:
    """Per-robot limits and one latch for the whole run."""

    def __init__(
        self, robots: list[tuple[str, SafetyConfig, np.ndarray, float, np.ndarray, object]]
    ) -> None:
        """`robots`: (name, limits, approach, sensor range N, initial X_c, kinematics or None)."""
        self.names = [r[0] for r in robots]
        self.state: list[_RobotState] = []
        for _, lim, approach, range_n, x0, kin in robots:
            if kin is not None:
                m = kin.robot
                lower, upper, vel = m.lower[m.actuated], m.upper[m.actuated], m.velocity[m.actuated]
            else:
                lower = upper = vel = np.zeros(0)
            self.state.append(
                _RobotState(lim, approach, range_n, lower, upper, vel, np.array(x0, float))
            )
        self.events: list[EventRecord] = []
        self.counts: dict[str, int] = {}
        self.stopped_at: float | None = None
        self.stop_reason = ""
        self._x_stop: list[np.ndarray] = []

    # --- bookkeeping --------------------------------------------------------------------

    def _note(self, i: int, t: float, d: Decision) -> None:
        """Count every tick of an action; log its start (CLAMP, HOLD) or itself (SAFE_STOP)."""
        key = f"{d.action.name}:{d.code}"
        self.counts[key] = self.counts.get(key, 0) + 1
        st = self.state[i]
        if not st.active.get(key):  # log the start of each condition, count every tick
            st.active[key] = True
            level = 2 if d.action == Action.SAFE_STOP else 1
            self.events.append(
                EventRecord(
                    t,
                    f"safety.{d.action.name.lower()}",
                    level,
                    {
                        "robot": self.names[i],
                        "code": d.code,
                        "value": f"{d.value:.6g}",
                        "limit": f"{d.limit:.6g}",
                        "message": f"{self.names[i]}: "
                        + (d.detail or f"{d.code} {d.value:.4g} (limit {d.limit:.4g})"),
                    },
                )
            )

    def _clear(self, i: int, code: str) -> None:
        active = self.state[i].active
        if active:  # nearly always empty: skip the key building
            for action in (Action.CLAMP, Action.HOLD):
                active.pop(f"{action.name}:{code}", None)

    def _stop(self, i: int, t: float, d: Decision, positions: list[np.ndarray]) -> None:
        if self.stopped_at is None:
            self.stopped_at = t
            self.stop_reason = f"{self.names[i]}: " + (
                d.detail or f"{d.code} = {d.value:.4g} (limit {d.limit:.4g})"
            )
            self._x_stop = [p.copy() for p in positions] or [s.previous.copy() for s in self.state]
        self._note(i, t, d)

    @property
    def stopped(self) -> bool:
        """A SAFE_STOP has latched."""
        return self.stopped_at is not None

    def finished(self, t: float) -> bool:
        """The stop's ramp is over: the run can end."""
        if self.stopped_at is None:
            return False
        ramp = max(s.limits.stop_ramp_s for s in self.state)
        return t - self.stopped_at >= ramp + 0.1

    # --- the per-tick checks --------------------------------------------------------------

    def sense(
        self, i: int, t: float, force_n: float, age_s: float, positions: list[np.ndarray]
    ) -> bool:
        """Check a force sample; True if the controller may use it (else it HOLDs)."""
        st = self.state[i]
        d = check_force(st.limits, force_n, age_s, st.range_n)
        if d.action == Action.SAFE_STOP:
            self._stop(i, t, d, positions)
            return False
        if d.action == Action.HOLD:
            self._note(i, t, d)
            return False
        self._clear(i, "sensor.stale")
        return not self.stopped

    def link(self, i: int, t: float, code: str, message: str, positions: list[np.ndarray]) -> None:
        """A robot's link failed (hardware): SAFE_STOP at once, with the driver's message."""
        self._stop(i, t, Decision(Action.SAFE_STOP, code, math.nan, math.nan, message), positions)

    def overruns(self, t: float, consecutive: int, positions: list[np.ndarray]) -> None:
        """The wall-clock loop missed `consecutive` deadlines in a row: SAFE_STOP past the limit."""
        limit = min(s.limits.max_consecutive_overruns for s in self.state)
        if consecutive >= limit and self.stopped_at is None:
            d = Decision(
                Action.SAFE_STOP,
                "loop.overruns",
                consecutive,
                limit,
                f"the control loop missed {consecutive} deadlines in a row (limit {limit}): "
                "lower rate_hz or unload the machine",
            )
            self._stop(0, t, d, positions)

    def offset(self, i: int, t: float, offset_m: float, controller_clamped: bool) -> float:
        """X_r within +-max_offset_m (the controller's anti-windup, enforced here as well)."""
        limit = self.state[i].limits.max_offset_m
        if not math.isfinite(offset_m):
            self._stop(i, t, Decision(Action.SAFE_STOP, "offset.not_finite", offset_m, limit), [])
            return 0.0
        bounded = max(-limit, min(limit, offset_m))
        if controller_clamped or bounded != offset_m:
            self._note(i, t, Decision(Action.CLAMP, "offset.limit", offset_m, limit))
        else:
            self._clear(i, "offset.limit")
        return bounded

    def command(self, i: int, t: float, x_c: np.ndarray, positions: list[np.ndarray]) -> np.ndarray:
        """The X_c to send (world, m): limited, or the stop trajectory once latched."""
        st = self.state[i]
        if self.stopped_at is not None:
            out = stop_command(st.limits, self._x_stop[i], st.approach, t - self.stopped_at)
        else:
            out, d = limit_command(st.limits, x_c, st.previous)
            if d.action == Action.SAFE_STOP:
                self._stop(i, t, d, positions)
                out = stop_command(st.limits, self._x_stop[i], st.approach, 0.0)
            elif d.action == Action.CLAMP:
                self._note(i, t, d)
            else:
                self._clear(i, "command.step")
                self._clear(i, "command.workspace")
        st.previous[:] = out
        return out

    def after_motion(
        self,
        i: int,
        t: float,
        ik_ok: bool,
        q: np.ndarray,
        dq: np.ndarray,
        positions: list[np.ndarray],
    ) -> None:
        """Check the motion controller's IK and the measured joints."""
        st = self.state[i]
        if self.stopped_at is None:
            d = check_joints(st.limits, q, dq, st.lower, st.upper, st.velocity)
            if d.action == Action.SAFE_STOP:
                self._stop(i, t, d, positions)
        if ik_ok:
            st.unreachable_since = None
            self._clear(i, "ik.unreachable")
            return
        if st.unreachable_since is None:
            st.unreachable_since = t
        held = t - st.unreachable_since
        d = Decision(Action.HOLD, "ik.unreachable", held, st.limits.unreachable_timeout_s)
        if held > st.limits.unreachable_timeout_s and self.stopped_at is None:
            self._stop(
                i,
                t,
                Decision(Action.SAFE_STOP, "ik.unreachable", held, st.limits.unreachable_timeout_s),
                positions,
            )
        else:
            self._note(i, t, d)
