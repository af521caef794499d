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
from coopgrasp.core.records import EventRecord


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
    if force_n < -lim.negative_force_n:  # a force sensor reads no pull: it is broken
        return Decision(Action.SAFE_STOP, "force.negative", force_n, -lim.negative_force_n)
    if age_s > lim.sensor_timeout_s:
        return Decision(Action.SAFE_STOP, "sensor.stale", age_s, lim.sensor_timeout_s)
    if age_s > 0.0:
        return Decision(Action.HOLD, "sensor.stale", age_s, lim.sensor_timeout_s)
    return OK


def check_stuck(lim: SafetyConfig, force_n: float, unchanged_s: float, moved_m: float) -> Decision:
    """A reading (N) that has not changed for `unchanged_s` while X_r moved `moved_m` (m) since:
    stuck, unless it sits at zero (no contact reads the same, a stuck zero cannot be told from
    it by measurement)."""
    if (
        unchanged_s >= lim.stuck_time_s
        and abs(moved_m) > lim.stuck_offset_m
        and force_n > lim.negative_force_n
    ):
        return Decision(
            Action.SAFE_STOP,
            "sensor.stuck",
            moved_m,
            lim.stuck_offset_m,
            f"sensor.stuck: the force reading stayed {force_n:.4g} N for {unchanged_s:.3g} s "
            f"while the offset moved {abs(moved_m) * 1e3:.3g} mm (limit "
            f"{lim.stuck_offset_m * 1e3:.3g} mm): check the sensor and its cable",
        )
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
    names: tuple[str, ...] = (),
) -> Decision:
    """Measured joints within their limits? (rad, rad/s; URDF limits of the actuated joints,
    `names` the joints' URDF names for the messages; by index where not given).

    The margin narrows the URDF's range: a joint may come within `joint_margin_rad` of a limit."""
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
        name = names[i] if i < len(names) else str(i)
        if not (math.isfinite(qi) and math.isfinite(vi)):
            return Decision(Action.SAFE_STOP, f"joint.not_finite[{name}]", math.nan, 0.0)
        if qi > hi - margin:
            return Decision(Action.SAFE_STOP, f"joint.position[{name}]", qi, hi - margin)
        if qi < lo + margin:
            return Decision(Action.SAFE_STOP, f"joint.position[{name}]", qi, lo + margin)
        return Decision(Action.SAFE_STOP, f"joint.velocity[{name}]", vi, scale * vmax)
    return OK


def stop_command(
    lim: SafetyConfig, x_stop: np.ndarray, approach: np.ndarray, elapsed_s: float
) -> np.ndarray:
    """The SAFE_STOP command: from where the finger was, back off along the approach (m)."""
    ramp = min(1.0, max(0.0, elapsed_s / lim.stop_ramp_s))
    return x_stop - approach * (lim.stop_retreat_m * ramp)


@dataclass(frozen=True)
class SupervisedRobot:
    """What the supervisor knows of one robot."""

    name: str  # robot name (in every message)
    limits: SafetyConfig  # its limits
    approach: np.ndarray  # unit approach direction (world)
    range_n: float  # where its force sensor saturates (N): the sensor's own `range_n`
    initial_command_m: np.ndarray  # X_c before the first tick (world, m)
    position_m: np.ndarray  # live view of its measured fingertip position (world, m)
    lower_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))  # actuated joint limits
    upper_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    velocity_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_names: tuple[str, ...] = ()  # the actuated joints' URDF names


#: the CLAMP / HOLD codes that a tick with every check passing clears (sense, command, check)
_CLEARED_BY_A_NORMAL_TICK = (
    "sensor.stale",
    "offset.limit",
    "command.step",
    "command.workspace",
    "ik.unreachable",
)


@dataclass
class _RobotState:
    robot: SupervisedRobot
    previous: np.ndarray  # last X_c sent
    offset_m: float = 0.0  # the X_r in force (m)
    active: dict[str, bool] = field(default_factory=dict)  # "ACTION:code" conditions in force
    unreachable_since: float | None = None
    last_force_n: float = math.nan  # the last fresh reading (N) ...
    changed_at_s: float = 0.0  # ... since when it has had this value (s) ...
    offset_at_change_m: float = 0.0  # ... and X_r then (m)
    changed: bool = False  # the reading has changed at least once (it can be told stuck)


class Supervisor:
    """Per-robot limits and one latch for the whole run.

    Per robot and tick the loop calls it three times: `sense` (the force sample), `command`
    (the offset and X_c), `check` (the IK and the measured joints)."""

    def __init__(self, robots: list[SupervisedRobot]) -> None:
        self.robots = robots
        self.names = [r.name for r in robots]
        self.state = [_RobotState(r, np.array(r.initial_command_m, float)) for r in robots]
        self.events: list[EventRecord] = []
        self.counts: dict[str, int] = {}
        self.stopped_at: float | None = None
        self.stop_reason = ""
        self._x_stop: list[np.ndarray] = []
        self._ramp_s = max((r.limits.stop_ramp_s for r in robots), default=0.0)

    def offset_m(self, i: int) -> float:
        """Robot i's admittance offset X_r now in force (m, along its approach)."""
        return self.state[i].offset_m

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

    def passed(self, i: int) -> None:
        """Robot i had a tick in which every check passed (the native path's normal tick, which
        does not call the checks one by one): the conditions such a tick clears are over."""
        st = self.state[i]
        st.unreachable_since = None
        for code in _CLEARED_BY_A_NORMAL_TICK:
            self._clear(i, code)

    def _stop(self, i: int, t: float, d: Decision) -> None:
        if self.stopped_at is None:
            self.stopped_at = t
            self.stop_reason = f"{self.names[i]}: " + (
                d.detail or f"{d.code} = {d.value:.4g} (limit {d.limit:.4g})"
            )
            # the stop backs off from where each finger really is
            self._x_stop = [r.position_m.copy() for r in self.robots]
        self._note(i, t, d)

    @property
    def stopped(self) -> bool:
        """A SAFE_STOP has latched."""
        return self.stopped_at is not None

    def finished(self, t: float) -> bool:
        """The stop's ramp is over: the run can end."""
        if self.stopped_at is None:
            return False
        return t - self.stopped_at >= self._ramp_s + 0.1

    # --- the per-tick checks --------------------------------------------------------------

    def sense(self, i: int, t: float, force_n: float, age_s: float) -> bool:
        """Check a force sample; True if the controller may use it (else it HOLDs)."""
        st = self.state[i]
        d = check_force(st.robot.limits, force_n, age_s, st.robot.range_n)
        if d.action == Action.SAFE_STOP:
            self._stop(i, t, d)
            return False
        if d.action == Action.HOLD:
            self._note(i, t, d)
            return False
        self._clear(i, "sensor.stale")
        if force_n != st.last_force_n:  # nearly every tick: noise moves the reading
            st.changed = st.changed or st.last_force_n == st.last_force_n  # not the first
            st.last_force_n, st.changed_at_s, st.offset_at_change_m = force_n, t, st.offset_m
        elif st.changed and self.stopped_at is None:
            d = check_stuck(
                st.robot.limits, force_n, t - st.changed_at_s, st.offset_m - st.offset_at_change_m
            )
            if d.action == Action.SAFE_STOP:
                self._stop(i, t, d)
                return False
        return not self.stopped

    def command(
        self,
        i: int,
        t: float,
        offset_m: float | None,
        controller_clamped: bool,
        x_d: np.ndarray,
        out: np.ndarray,
    ) -> np.ndarray:
        """X_c = X_d + X_r a into `out` (world, m): the controller's new offset (None: hold the
        last one) within +-max_offset_m, the step and workspace limits, or the stop trajectory
        once latched."""
        st = self.state[i]
        lim = st.robot.limits
        if offset_m is not None:
            st.offset_m = self._bounded_offset(i, t, offset_m, controller_clamped)
        np.multiply(st.robot.approach, st.offset_m, out=out)
        out += x_d
        if self.stopped_at is not None:
            out[:] = stop_command(lim, self._x_stop[i], st.robot.approach, t - self.stopped_at)
        else:
            limited, d = limit_command(lim, out, st.previous)
            if d.action == Action.SAFE_STOP:
                self._stop(i, t, d)
                out[:] = stop_command(lim, self._x_stop[i], st.robot.approach, 0.0)
            elif d.action == Action.CLAMP:
                self._note(i, t, d)
                out[:] = limited
            else:
                self._clear(i, "command.step")
                self._clear(i, "command.workspace")
        st.previous[:] = out
        return out

    def _bounded_offset(self, i: int, t: float, offset_m: float, controller_clamped: bool) -> float:
        """X_r within +-max_offset_m (the controller's anti-windup, enforced here as well)."""
        limit = self.state[i].robot.limits.max_offset_m
        if not math.isfinite(offset_m):
            self._stop(i, t, Decision(Action.SAFE_STOP, "offset.not_finite", offset_m, limit))
            return self.state[i].offset_m
        bounded = max(-limit, min(limit, offset_m))
        if controller_clamped or bounded != offset_m:
            self._note(i, t, Decision(Action.CLAMP, "offset.limit", offset_m, limit))
        else:
            self._clear(i, "offset.limit")
        return bounded

    def check(self, i: int, t: float, target_ok: bool, q: np.ndarray, dq: np.ndarray) -> None:
        """Check the motion controller's target (IK) and the measured joints."""
        st = self.state[i]
        r = st.robot
        if self.stopped_at is None:
            d = check_joints(
                r.limits, q, dq, r.lower_rad, r.upper_rad, r.velocity_rad_s, r.joint_names
            )
            if d.action == Action.SAFE_STOP:
                self._stop(i, t, d)
        if target_ok:
            if st.unreachable_since is not None:
                st.unreachable_since = None
                self._clear(i, "ik.unreachable")
            return
        if st.unreachable_since is None:
            st.unreachable_since = t
        held = t - st.unreachable_since
        timeout = r.limits.unreachable_timeout_s
        if held > timeout and self.stopped_at is None:
            self._stop(i, t, Decision(Action.SAFE_STOP, "ik.unreachable", held, timeout))
        else:
            self._note(i, t, Decision(Action.HOLD, "ik.unreachable", held, timeout))

    # --- what happens outside the per-robot chain ----------------------------------------

    def link(self, i: int, t: float, code: str, message: str) -> None:
        """A robot's link failed (hardware): SAFE_STOP at once, with the driver's message."""
        self._stop(i, t, Decision(Action.SAFE_STOP, code, math.nan, math.nan, message))

    def recorder_lag(self, t: float, lag_s: float, limit_s: float, writer: str) -> None:
        """The log's writer has owed a flush for `lag_s` (wall s): past `limit_s`, a SAFE_STOP
        through the normal ramp (a wall-clock loop never waits for its log). The reason names
        the writer, not a robot (the event is filed under the first robot, as loop.overruns)."""
        if lag_s < limit_s or self.stopped_at is not None:
            return
        message = (
            f"{writer} has not written the rows flushed {lag_s:.2f} s ago (limit "
            f"{limit_s:.2f} s): a wall-clock loop does not wait for its log (a stalled disk, or "
            "a stopped writer process?)"
        )
        self._stop(0, t, Decision(Action.SAFE_STOP, "recorder.lag", lag_s, limit_s, message))
        self.stop_reason = f"recorder.lag: {message}"

    def overruns(self, t: float, consecutive: int) -> None:
        """The wall-clock loop missed `consecutive` deadlines in a row: SAFE_STOP past the limit."""
        limit = min(s.robot.limits.max_consecutive_overruns for s in self.state)
        if consecutive >= limit and self.stopped_at is None:
            d = Decision(
                Action.SAFE_STOP,
                "loop.overruns",
                consecutive,
                limit,
                f"the control loop missed {consecutive} deadlines in a row (limit {limit}): "
                "lower rate_hz or unload the machine",
            )
            self._stop(0, t, d)
