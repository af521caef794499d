"""How much of its friction cone each contact uses: |f_t| / (mu f_n) of the true contacts.

From the recorded true contact forces (`contact_normal`, `contact_tangential` of a History or
a LogData; backends with ReportsTrueContacts). 1 is the cone's edge: the contact slides.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from coopgrasp.analysis.grasp import CONTACT


@dataclass(frozen=True)
class ConeUsage:
    """One contact's worst use of its friction cone while holding."""

    robot: str
    max_fraction: float | None  # max |f_t| / (mu f_n) while holding (None: never in contact)
    at_s: float | None  # when
    margin: float | None  # 1 - max_fraction: how far the worst moment was from sliding

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return asdict(self)


def cone_fraction(data: Any, friction: float) -> np.ndarray | None:
    """|f_t| / (mu f_n) per tick and robot (NaN without contact); None if not recorded."""
    ratio = data.cone_ratio
    if ratio is None or not np.isfinite(ratio).any():
        return None
    return ratio[: data.count] / friction


def hold_start(data: Any, events: list[Any]) -> int:
    """First tick of the hold: the support's withdrawal (or the first all-finger contact);
    before, the fingers slide over a block that rests on its support."""
    n = data.count
    t = data.t_s[:n]
    force, fref = data.force[:n], data.force_ref[:n]
    k0 = int(np.argmax(np.all(force > CONTACT * np.maximum(fref, 1e-3), axis=1)))
    withdrawn = [e.t_s for e in events if e.name == "withdraw_support"]
    if withdrawn:
        k0 = max(k0, int(np.searchsorted(t, withdrawn[0])))
    return k0


def cone_usage(data: Any, events: list[Any], friction: float | None) -> list[ConeUsage] | None:
    """Each contact's worst cone use while holding; None when the run has no contact forces
    or the friction is unknown."""
    if friction is None or friction <= 0:
        return None
    frac = cone_fraction(data, friction)
    if frac is None:
        return None
    k0 = hold_start(data, events)
    t = data.t_s[: data.count]
    out = []
    for i, name in enumerate(data.robot_names):
        col = frac[k0:, i]
        if not np.isfinite(col).any():
            out.append(ConeUsage(name, None, None, None))
            continue
        k = int(np.nanargmax(col))
        worst = float(col[k])
        out.append(ConeUsage(name, worst, float(t[k0 + k]), 1.0 - worst))
    return out
