"""Closed-form bounds of the admittance loop (docs/design.md section 1, docs/claims.md).

Two results an experiment's checks and claims are built on:

- The one-tick-delay bound, per finger. The measured force is the previous tick's, so with the
  finger's position following X_r one tick later the discrete loop of one finger against the
  object is (x its advance into the object, F = K_o x + c (x_k - x_{k-1}) / dt the contact with
  its damping differenced over the tick)

      x_{k+1} = x_k - G [(dt + alpha) F_k - alpha F_{k-1}]

  whose characteristic polynomial is

      z^3 - [1 - k1 (dt + alpha)] z^2 - [k1 alpha + k2 (dt + alpha)] z + k2 alpha,
      k1 = (K_o + c/dt) G,  k2 = (c/dt) G.

  At the frequency it chatters at (half the rate) a light object does not move, so each
  finger's own G governs (not the grasp's mean gain). The bound on alpha is where a root
  reaches the unit circle; for c = 0 it is alpha G K_o < 1 - G K_o dt / 2.

- The time constants of the grasp with ideal motion: tau = (1 + alpha G K_o) / (G K_o) for one
  finger against a fixed object; for p fingers on a free light object the modes of N^T G N on
  the balanced force sets N (`grasp_time_constants_s` in control/admittance.py), here with
  each finger's own alpha.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


def delay_polynomial(
    gain_m_per_n_s: float,
    alpha_s: float,
    stiffness_n_per_m: float,
    damping_n_s_per_m: float,
    dt_s: float,
) -> np.ndarray:
    """Coefficients (highest power first) of the one-tick-delay loop's characteristic
    polynomial of one finger against an immovable object (module docstring)."""
    k2 = damping_n_s_per_m / dt_s * gain_m_per_n_s
    k1 = stiffness_n_per_m * gain_m_per_n_s + k2
    h = dt_s + alpha_s
    return np.array([1.0, -(1.0 - k1 * h), -(k1 * alpha_s + k2 * h), k2 * alpha_s])


def delay_spectral_radius(
    gain_m_per_n_s: float,
    alpha_s: float,
    stiffness_n_per_m: float,
    damping_n_s_per_m: float,
    dt_s: float,
) -> float:
    """Largest |root| of `delay_polynomial`: below 1 the loop converges, above it chatters."""
    roots = np.roots(
        delay_polynomial(gain_m_per_n_s, alpha_s, stiffness_n_per_m, damping_n_s_per_m, dt_s)
    )
    return float(np.max(np.abs(roots)))


def delay_bound_alpha_s(
    gain_m_per_n_s: float,
    stiffness_n_per_m: float,
    damping_n_s_per_m: float,
    dt_s: float,
    alpha_max_s: float = 1e4,
) -> float:
    """The largest alpha (s) for which every root of `delay_polynomial` is inside the unit
    circle: 0 when the loop is unstable already at alpha = 0, inf when it is stable up to
    `alpha_max_s`. Bisection on the spectral radius from a geometric scan (the first
    crossing from alpha = 0, to 1e-9 relative)."""

    def rho(a: float) -> float:
        return delay_spectral_radius(gain_m_per_n_s, a, stiffness_n_per_m, damping_n_s_per_m, dt_s)

    if rho(0.0) >= 1.0:
        return 0.0
    lo, hi = 0.0, math.nan
    for a in np.geomspace(1e-6, alpha_max_s, 400):
        if rho(float(a)) >= 1.0:
            hi = float(a)
            break
        lo = float(a)
    if math.isnan(hi):
        return math.inf
    while hi - lo > 1e-9 * hi:
        mid = 0.5 * (lo + hi)
        if rho(mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo


def slowest_time_constant_s(
    gains_m_per_n_s: Sequence[float],
    alphas_s: Sequence[float],
    stiffness_n_per_m: float,
    approaches: Sequence[Sequence[float]],
    free_object: bool,
) -> float:
    """The slowest closed-form time constant (s) of the grasp's force errors (ideal motion,
    linear springs of stiffness K_o, constant F_r).

    `free_object` False (or one finger): each finger against a fixed object, the largest
    (1 + alpha_i G_i K_o) / (G_i K_o). True: p fingers on a free light object; with N the
    balanced force sets (null space of the approach directions), M = N^T G N and
    B = N^T diag(alpha_i G_i) N, the modes solve (I + K_o B) c' = -K_o M c, so the time
    constants are the eigenvalues of (K_o M)^-1 (I + K_o B): 1 / (g K_o) + alpha for equal
    alphas, g an eigenvalue of N^T G N (the mean gain for a two-finger pinch)."""
    g = np.asarray(gains_m_per_n_s, float)
    al = np.asarray(alphas_s, float)
    k = stiffness_n_per_m
    if not free_object or len(g) == 1:
        return float(np.max((1.0 + al * g * k) / (g * k)))
    a = np.asarray(approaches, float)
    _, sv, vt = np.linalg.svd(a.T)
    rank = int(np.sum(sv > 1e-9 * max(1.0, float(sv.max(initial=0.0)))))
    basis = vt[rank:].T
    if basis.shape[1] == 0:  # the directions balance no force set: nothing settles
        return math.inf
    m = basis.T @ np.diag(g) @ basis
    b = basis.T @ np.diag(al * g) @ basis
    taus = np.linalg.eigvals(np.linalg.solve(k * m, np.eye(len(m)) + k * b))
    return float(np.max(taus.real))


def balanced_force_set(
    force_refs_n: Sequence[float], approaches: Sequence[Sequence[float]]
) -> tuple[np.ndarray, float]:
    """(the balanced set nearest to F_r in least squares, |sum_i F_r,i a_i| in N).

    The object needs no net force: sum_i F_i a_i = 0 with a_i the (unit) approach directions.
    The nearest balanced set is F_r's projection onto the null space of [a_1 ... a_p]."""
    f = np.asarray(force_refs_n, float)
    a = np.asarray(approaches, float)
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    net = float(np.linalg.norm(a.T @ f))
    _, sv, vt = np.linalg.svd(a.T)
    rank = int(np.sum(sv > 1e-9 * max(1.0, float(sv.max(initial=0.0)))))
    basis = vt[rank:].T
    return basis @ (basis.T @ f), net


def stiffness_range(
    stiffness_n_per_m: float, declared: Sequence[float] | None
) -> tuple[float, float]:
    """The K_o range (N/m) the claims and checks hold over: the declared
    `uncertain.stiffness_n_per_m`, widened to the run's own K_o if that lies outside it
    (a run is judged at what it is)."""
    if declared is None:
        return stiffness_n_per_m, stiffness_n_per_m
    return min(declared[0], stiffness_n_per_m), max(declared[1], stiffness_n_per_m)


@dataclass(frozen=True)
class TimeConstant:
    """The slowest closed-form time constant of an experiment over its declared K_o range."""

    tau_s: float  # the slowest time constant (s)
    stiffness_n_per_m: float  # the K_o it is at (the softest of the range)
    formula: str  # how it follows, with the numbers (for a claim's message)


def experiment_time_constant(experiment: Mapping[str, Any]) -> TimeConstant | None:
    """The slowest time constant of an experiment, from its data (a loaded experiment's
    `model_dump()`, or the resolved YAML a log embeds): the fingers with the optimal
    admittance controller, their approach directions, the object's K_o and its declared
    range, and whether the object is fixed. None: no such finger."""
    from coopgrasp.config.components import OptimalAdmittanceConfig

    fingers = []
    for name, entry in (experiment.get("robots") or {}).items():
        ctrl = entry.get("controller") or {}
        if ctrl.get("type") != "optimal_admittance":
            continue
        c = OptimalAdmittanceConfig.model_validate(ctrl)
        fingers.append((name, c.gamma * c.stiffness, c.alpha, entry.get("approach_axis")))
    if not fingers:
        return None
    obj = experiment.get("object") or {}
    k_nom = float(obj.get("stiffness_n_per_m", 800.0))
    declared = (experiment.get("uncertain") or {}).get("stiffness_n_per_m")
    k_lo, k_hi = stiffness_range(k_nom, declared)
    fixed = bool((experiment.get("backend") or {}).get("object_fixed", False))
    free = not fixed and len(fingers) > 1
    gains = [g for _, g, _, _ in fingers]
    alphas = [a for _, _, a, _ in fingers]
    approaches = [a for _, _, _, a in fingers]
    tau, k_o = max(
        (slowest_time_constant_s(gains, alphas, k, approaches, free), k) for k in {k_lo, k_hi}
    )
    names = ", ".join(n for n, *_ in fingers)
    if declared is not None and not declared[0] <= k_nom <= declared[1]:
        where = (
            f"K_o = {k_o:g} N/m (the run's own {k_nom:g} N/m is outside the declared "
            f"[{declared[0]:g}, {declared[1]:g}] N/m: the range is widened to it)"
        )
    elif k_lo == k_hi:
        where = f"K_o = {k_o:g} N/m"
    else:
        where = f"K_o = {k_o:g} N/m, the softest of [{k_lo:g}, {k_hi:g}] N/m"
    if not math.isfinite(tau):
        return TimeConstant(tau, k_o, "no balanced force set: nothing settles")
    alpha = max(alphas)
    if not free:
        formula = f"tau = (1 + alpha G K_o) / (G K_o) = {tau:.3g} s (the slowest of {names})"
    elif len(fingers) == 2:
        mean = 1.0 / (k_o * (tau - alpha)) if len(set(alphas)) == 1 else float(np.mean(gains))
        formula = (
            f"tau = (1 + alpha G_mean K_o) / (G_mean K_o) = {tau:.3g} s "
            f"(G_mean = {mean:.3g} m/(N s), the mean of {names})"
        )
    else:
        formula = f"tau = {tau:.3g} s (the slowest mode of N^T G N of {names})"
    return TimeConstant(tau, k_o, f"{formula}, alpha = {alpha:g} s, {where}")
