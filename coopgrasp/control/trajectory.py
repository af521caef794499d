"""Desired end-effector trajectories X_d(t) in the world frame (metres, seconds)."""

from __future__ import annotations

import bisect
import math

import numpy as np

from coopgrasp.config.components import SinusoidConfig, WaypointsConfig
from coopgrasp.config.schema import SumTrajectoryConfig
from coopgrasp.core.setup import ComponentContext


def min_jerk(s: float) -> float:
    """Minimum-jerk blend 10s^3 - 15s^4 + 6s^5 of a phase s in [0, 1]."""
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


class Waypoints:
    """Timed waypoints, min-jerk (or linear) between them, held outside their time span."""

    def __init__(self, config: WaypointsConfig, ctx: object = None) -> None:
        self.config = config
        self.times = [p.t_s for p in config.points]
        self._blend = min_jerk if config.interpolation == "min_jerk" else (lambda s: s)
        self._points: np.ndarray | None = None
        self.needs_start = any(p.at == "start" for p in config.points)
        if not self.needs_start:
            self.bind_start(np.zeros(3))

    def bind_start(self, start_m: np.ndarray) -> None:
        """Resolve `at: start` waypoints to the end effector's initial position (m)."""
        pts = [
            np.asarray(start_m if p.at == "start" else p.position_m, float)
            for p in self.config.points
        ]
        self._points = np.array(pts)

    def initial_position(self) -> np.ndarray | None:
        """X_d(0) if it does not depend on where the robot starts."""
        return None if self.needs_start else self.position(0.0, np.zeros(3))

    def position(self, t_s: float, out: np.ndarray) -> np.ndarray:
        """Write X_d(t) into `out` (m) and return it."""
        pts = self._points
        assert pts is not None, "bind_start() first"
        k = bisect.bisect_right(self.times, t_s)
        if k == 0:
            out[:] = pts[0]
        elif k == len(self.times):
            out[:] = pts[-1]
        else:
            t0, t1 = self.times[k - 1], self.times[k]
            b = self._blend((t_s - t0) / (t1 - t0))
            np.add(pts[k - 1] * (1.0 - b), pts[k] * b, out=out)
        return out


class Sinusoid:
    """An offset A sin(2 pi f (t - start) + phase) along an axis, with a linear fade-in."""

    needs_start = False

    def __init__(self, config: SinusoidConfig, ctx: object = None) -> None:
        self.config = config
        self.axis = np.asarray(config.axis, float)
        self.center = np.asarray(config.center_m, float)

    def bind_start(self, start_m: np.ndarray) -> None:
        """A sinusoid does not depend on the start."""

    def initial_position(self) -> np.ndarray | None:
        """X_d(0) (m)."""
        return self.position(0.0, np.zeros(3))

    def position(self, t_s: float, out: np.ndarray) -> np.ndarray:
        """Write the offset at t into `out` (m) and return it."""
        c = self.config
        tau = t_s - c.start_s
        if tau <= 0.0:
            out[:] = self.center
            return out
        ramp = 1.0 if c.ramp_s <= 0.0 else min(1.0, tau / c.ramp_s)
        amp = ramp * c.amplitude_m * math.sin(2.0 * math.pi * c.frequency_hz * tau + c.phase_rad)
        np.add(self.center, self.axis * amp, out=out)
        return out


class SumTrajectory:
    """X_d = the sum of several trajectories (e.g. waypoints plus a sinusoid)."""

    def __init__(self, config: SumTrajectoryConfig, ctx: ComponentContext) -> None:
        # each term is built by its own registered factory
        self.terms = [
            ctx.registries.trajectory.create(t, ctx, at=(*ctx.path, "terms", j))
            for j, t in enumerate(config.terms)
        ]
        terms = self.terms
        self.needs_start = any(t.needs_start for t in terms)
        self._tmp = np.zeros(3)

    def bind_start(self, start_m: np.ndarray) -> None:
        """Bind every term."""
        for t in self.terms:
            t.bind_start(start_m)

    def initial_position(self) -> np.ndarray | None:
        """X_d(0) if it does not depend on where the robot starts."""
        return None if self.needs_start else self.position(0.0, np.zeros(3))

    def position(self, t_s: float, out: np.ndarray) -> np.ndarray:
        """Write the sum at t into `out` (m) and return it."""
        out[:] = 0.0
        for term in self.terms:
            out += term.position(t_s, self._tmp)
        return out
