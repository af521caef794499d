"""Checks of a valid experiment that warn rather than refuse: the science may still be wrong.

`coopgrasp validate` prints them (for a sweep, per point); they never stop a run. The
formulas are in control/bounds.py and docs/claims.md.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coopgrasp.config.components import (
    IdealBackendConfig,
    MujocoBackendConfig,
    OptimalAdmittanceConfig,
    PybulletBackendConfig,
)
from coopgrasp.config.errors import dotted
from coopgrasp.control.bounds import balanced_force_set, delay_bound_alpha_s, stiffness_range

#: a declared F_r set is balanced when its net force is below this fraction of its mean |F_r|
BALANCE_TOLERANCE = 0.01


def object_fixed(backend: Any) -> bool:
    """Whether the experiment's object is static (a wall): no balance is needed then."""
    fixed_kinds = IdealBackendConfig | PybulletBackendConfig | MujocoBackendConfig
    return isinstance(backend, fixed_kinds) and backend.object_fixed


def _fingers(exp: Any) -> list[tuple[str, Any]]:
    return [
        (name, entry)
        for name, entry in exp.robots.items()
        if isinstance(entry.controller, OptimalAdmittanceConfig)
    ]


def validate_warnings(loaded: Any) -> list[str]:
    """Every warning of `coopgrasp validate` for one loaded experiment."""
    return delay_bound_warnings(loaded) + balance_warnings(loaded)


def delay_bound_warnings(loaded: Any) -> list[str]:
    """`file:line:col: warning: path: message` for every finger whose alpha is not inside its
    one-tick-delay bound (control/bounds.py: the roots of the loop's characteristic polynomial
    with the finger's own G, the object's declared contact damping c, and K_o over its
    declared range `uncertain.stiffness_n_per_m`, the stiffest being the worst)."""
    exp = loaded.model
    dt = exp.dt_s
    c = exp.object.damping_n_s_per_m
    k_lo, k_hi = stiffness_range(exp.object.stiffness_n_per_m, exp.uncertain.stiffness_n_per_m)
    out = []
    for name, entry in _fingers(exp):
        ctrl = entry.controller
        g = ctrl.gamma * ctrl.stiffness
        # the bound falls as K_o grows (k1 grows); both ends are checked all the same
        bound, k_o = min((delay_bound_alpha_s(g, k, c, dt), k) for k in {k_lo, k_hi})
        if ctrl.alpha < bound:
            continue
        path = ("robots", name, "controller", "alpha")
        loc = loaded.problem(path, "").location
        where = (
            f"K_o = {k_o:g} N/m"
            if k_lo == k_hi
            else f"K_o = {k_o:g} N/m, the stiffest of [{k_lo:g}, {k_hi:g}] N/m"
        )
        over = "no alpha >= 0 is" if bound == 0 else f"alpha < {bound:.4g} s is"
        margin = (
            ""
            if bound == 0
            else f" (alpha = {ctrl.alpha:g} s is {(ctrl.alpha / bound - 1) * 100:.0f} % past it)"
        )
        out.append(
            f"{loc}: warning: {dotted(path)}: with one tick of delay {over} stable{margin}: "
            f"a root of z^3 - [1 - k1 (dt + alpha)] z^2 - [k1 alpha + k2 (dt + alpha)] z "
            f"+ k2 alpha reaches the unit circle, k1 = (K_o + c/dt) G, k2 = (c/dt) G, with "
            f"G = gamma K = {g:.4g} m/(N s) of {name} (its own: at the chatter frequency the "
            f"object does not move), {where}, c = {c:g} N s/m (object.damping_n_s_per_m), "
            f"dt = {dt:g} s: the forces chatter and contact is lost; lower gamma or alpha"
        )
    return out


def balance_warnings(loaded: Any) -> list[str]:
    """A warning when the fingers' declared F_r are not in equilibrium on a free object:
    sum_i F_r,i a_i != 0 (a_i the approach directions) makes the object drift and X_r wind
    up. It names the least-squares nearest balanced set (control/bounds.py)."""
    exp = loaded.model
    fingers = _fingers(exp)
    if len(fingers) < 2 or object_fixed(exp.backend):
        return []
    refs = [e.controller.force_ref_n for _, e in fingers]
    approaches = [e.approach_axis for _, e in fingers]
    balanced, net = balanced_force_set(refs, approaches)
    scale = float(np.mean(np.abs(refs)))
    if scale <= 0 or net <= BALANCE_TOLERANCE * scale:
        return []
    name = fingers[0][0]
    path = ("robots", name, "controller", "force_ref_n")
    loc = loaded.problem(path, "").location
    names = ", ".join(n for n, _ in fingers)
    declared = ", ".join(f"{f:g}" for f in refs)
    if not np.any(np.abs(balanced) > 1e-9 * scale):
        suggestion = "no set of positive forces balances these approach directions"
    else:
        suggestion = "the nearest balanced set (least squares) is " + ", ".join(
            f"{n} {f:.4g} N" for (n, _), f in zip(fingers, balanced, strict=True)
        )
    return [
        f"{loc}: warning: {dotted(path)}: the declared F_r ({names}: {declared} N) are not in "
        f"equilibrium for the approach directions: sum F_r,i a_i = {net:.4g} N (more than "
        f"{BALANCE_TOLERANCE * 100:g} % of the mean F_r), so the object drifts, the forces "
        f"settle elsewhere and X_r winds up; {suggestion}"
    ]
