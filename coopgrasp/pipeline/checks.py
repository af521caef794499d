"""Checks of a valid experiment that warn rather than refuse: the science may still be wrong.

`coopgrasp validate` prints them (for a sweep, per point); they never stop a run.
"""

from __future__ import annotations

from typing import Any

from coopgrasp.config.components import (
    IdealBackendConfig,
    OptimalAdmittanceConfig,
    PybulletBackendConfig,
)
from coopgrasp.config.errors import dotted
from coopgrasp.control.admittance import delay_bound_margin, grasp_time_constants_s


def _object_fixed(backend: Any) -> bool:
    return isinstance(backend, IdealBackendConfig | PybulletBackendConfig) and backend.object_fixed


def delay_bound_warnings(loaded: Any) -> list[str]:
    """`file:line:col: warning: path: message` for every loop mode of the experiment that
    breaks the one-tick-delay bound alpha G K_o < 1 - G K_o dt / 2 (DESIGN.md section 1).

    G is the mode's gain: each finger's own against a fixed object, the balanced modes' of a
    free object (the mean gain for a pinch, `grasp_time_constants_s`); alpha the largest of
    the fingers', K_o the object's true stiffness."""
    exp = loaded.model
    fingers = [
        (name, entry)
        for name, entry in exp.robots.items()
        if isinstance(entry.controller, OptimalAdmittanceConfig)
    ]
    if not fingers:
        return []
    k_o = exp.object.stiffness_n_per_m
    dt = exp.dt_s
    gains = [e.controller.gamma * e.controller.stiffness for _, e in fingers]
    alpha = max(e.controller.alpha for _, e in fingers)
    modes: list[tuple[float, str, str]] = []  # (gain, who, which gain)
    if _object_fixed(exp.backend) or len(fingers) == 1:
        modes = [(g, name, "G") for g, (name, _) in zip(gains, fingers, strict=True)]
    else:
        approaches = [e.approach_axis for _, e in fingers]
        taus = grasp_time_constants_s(gains, 1.0, k_o, approaches)
        # tau = (1 + g K_o) / (g K_o) with alpha = 1 gives back each mode's gain g
        mode_gains = [1.0 / (k_o * (tau - 1.0)) for tau in taus]
        who = ", ".join(name for name, _ in fingers)
        modes = [(g, who, "the mean gain G") for g in mode_gains] or [
            (g, name, "G") for g, (name, _) in zip(gains, fingers, strict=True)
        ]
    out = []
    for g, who, label in modes:
        margin = delay_bound_margin(g, alpha, k_o, dt)
        if margin > 0:
            continue
        first = who.split(", ")[0]
        path = ("robots", first, "controller", "gamma")
        loc = loaded.problem(path, "").location
        gk = g * k_o
        out.append(
            f"{loc}: warning: {dotted(path)}: with one tick of delay the loop needs "
            f"alpha G K_o < 1 - G K_o dt/2, but alpha G K_o = {alpha * gk:.4g} and "
            f"1 - G K_o dt/2 = {1 - gk * dt / 2:.4g} ({label} = {g:.4g} m/(N s) of {who}, "
            f"K_o = {k_o:g} N/m, alpha = {alpha:g} s, dt = {dt:g} s): the forces oscillate "
            "and contact is lost; lower gamma or alpha"
        )
    return out
