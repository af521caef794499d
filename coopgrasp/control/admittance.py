"""The optimal admittance controller of the paper (eqs. 7-11), in the integral form of eq. 10.

    E   = F_r - F                                   force error (N)
    X_r = G * (integral_0^t E dt + alpha * (E(t) - E(0))),   G = gamma * K    (m)
    X_c = X_d + X_r * a                             a: the robot's approach direction

The integral form needs no numerical derivative of the (noisy) measured force.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

from coopgrasp.config.components import OptimalAdmittanceConfig


class AdmittanceParams(NamedTuple):
    """Parameters of one axis of the admittance law."""

    force_ref_n: float  # desired force F_r (N)
    gain_m_per_n_s: float  # G = gamma * K (m per N*s)
    alpha_s: float  # weight of the error derivative (s)
    offset_limit_m: float = math.inf  # |X_r| bound (the safety limit max_offset_m)


class AdmittanceState(NamedTuple):
    """Integrator state of one axis."""

    integral_n_s: float = 0.0  # integral of E dt (N*s)
    error0_n: float = math.nan  # E(0), set at the first step


def admittance_step(
    params: AdmittanceParams, state: AdmittanceState, force_n: float, dt_s: float
) -> tuple[float, float, bool, AdmittanceState]:
    """One control tick: measured force (N) -> (X_r in m, E in N, clamped, new state).

    Anti-windup: while |X_r| would pass `offset_limit_m`, X_r is held at the limit and the
    integral does not move (it resumes as soon as the error pulls X_r back inside).
    A non-finite value anywhere in the law (force, reference, gain, state) gives X_r = NaN,
    never a clamped full push: the supervisor stops on it (`offset.not_finite`).
    """
    error = params.force_ref_n - force_n
    error0 = error if math.isnan(state.error0_n) else state.error0_n
    integral = state.integral_n_s + error * dt_s
    offset = params.gain_m_per_n_s * (integral + params.alpha_s * (error - error0))
    limit = params.offset_limit_m
    if not math.isfinite(offset):  # an infinite gain or reference: never clamped into a push
        return math.nan, error, False, AdmittanceState(integral, error0)
    if abs(offset) <= limit:
        return offset, error, False, AdmittanceState(integral, error0)
    held = params.gain_m_per_n_s * (state.integral_n_s + params.alpha_s * (error - error0))
    offset = max(-limit, min(limit, held))
    return offset, error, True, AdmittanceState(state.integral_n_s, error0)


def time_constant_s(
    gain_m_per_n_s: float, alpha_s: float, object_stiffness_n_per_m: float
) -> float:
    """Closed-form time constant of the loop with ideal motion: (1 + alpha G K_o) / (G K_o)."""
    gk = gain_m_per_n_s * object_stiffness_n_per_m
    return (1.0 + alpha_s * gk) / gk


class OptimalAdmittance:
    """Thin stateful shell around `admittance_step` for one robot's force axis."""

    def __init__(self, config: OptimalAdmittanceConfig, ctx: Any = None) -> None:
        safety = ctx.safety if ctx is not None else None
        limit = safety.max_offset_m if safety is not None else math.inf
        self.params = AdmittanceParams(
            config.force_ref_n, config.gamma * config.stiffness, config.alpha, limit
        )
        self.state = AdmittanceState()
        self.last_error_n = 0.0
        self.clamped = False  # the last step hit the offset limit

    @property
    def force_ref_n(self) -> float:
        """Desired force F_r (N)."""
        return self.params.force_ref_n

    def reset(self) -> None:
        """Forget the integral and E(0)."""
        self.state = AdmittanceState()

    def step(self, force_n: float, dt_s: float) -> float:
        """Measured force (N) -> offset X_r along the approach direction (m)."""
        offset, self.last_error_n, self.clamped, self.state = admittance_step(
            self.params, self.state, force_n, dt_s
        )
        return offset


def grasp_time_constants_s(
    gains_m_per_n_s: Sequence[float],
    alpha_s: float,
    object_stiffness_n_per_m: float,
    approaches: Sequence[Sequence[float]],
) -> list[float]:
    """Closed-form time constants (s) of p fingers pinching a free, light object.

    Ideal motion, linear springs of the same K_o, constant F_r, frictionless and massless
    object (it moves in the span of the approach directions a_i until the forces balance).
    Finger i's force is f_i = K_o (u_i - a_i . y) with u_i its advance along a_i and y the
    object's displacement; the force balance sum_i f_i a_i = 0 fixes y, so f = K_o P u with P
    the projector onto the balanced force sets N (p-vectors w with sum_i w_i a_i = 0). The
    error e = F_r 1 - f lives in N when F_r 1 does (e.g. symmetric placements), and eq. 10
    gives (I + alpha K_o N^T G N) c' = -K_o N^T G N c for e = N c, G = diag(G_i). Each
    eigenvalue g of N^T G N is one mode, tau = (1 + alpha g K_o) / (g K_o). For two opposed
    fingers, or three at 120 degrees in a plane, N is the one direction (1, ..., 1): g is the
    mean gain, so every force follows one curve whatever the gains' spread.
    """
    import numpy as np

    a = np.asarray(approaches, float)
    gains = np.diag(np.asarray(gains_m_per_n_s, float))
    _, sv, vt = np.linalg.svd(a.T)  # (3, p): the null space of a^T is the balanced sets
    rank = int(np.sum(sv > 1e-9 * max(1.0, float(sv.max(initial=0.0)))))
    basis = vt[rank:].T
    if basis.shape[1] == 0:
        return []
    modes = np.linalg.eigvalsh(basis.T @ gains @ basis)
    k = object_stiffness_n_per_m
    return [float((1.0 + alpha_s * g * k) / (g * k)) for g in modes]


def delay_bound_margin(
    mean_gain_m_per_n_s: float, alpha_s: float, object_stiffness_n_per_m: float, dt_s: float
) -> float:
    """How far the discrete loop with one tick of delay is inside its stability bound.

    With the measured force one tick old the loop needs alpha G K_o < 1 - G K_o dt / 2
    (docs/design.md section 1); returns (1 - G K_o dt / 2) - alpha G K_o, negative when broken."""
    gk = mean_gain_m_per_n_s * object_stiffness_n_per_m
    return (1.0 - gk * dt_s / 2.0) - alpha_s * gk
