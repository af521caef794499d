"""When was the grasp lost? The one judgement of the project, from a run's arrays alone.

It works on the live `History` and on a log read back (`LogData`) alike, and uses a
`grasp.lost` event when the run logged one (pipeline/truth.py's verdict in the loop, from the
true force; its `since_s` is when the loss began). A SAFE_STOP's release is not a loss: the
run is judged up to the stop.
Otherwise the grasp is lost at the first of (counted from the support's withdrawal where the
run has one: until then the support carries the object):
- a finger's true contact force (the measured one where the true force is unknown, on
  hardware) stays below `lost_force_fraction` x F_r for `lost_for_s`, after every finger
  first touched the object;
- the object has dropped more than `max_drop_m` along gravity (world -z) since then.
A run whose fingers never all touch the object never held it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from coopgrasp.config.claims import GraspHeldClaim

#: a finger touches when its measured force exceeds this fraction of F_r (above sensor noise)
CONTACT = 0.1
#: the event a supervisor logs when it judges the grasp lost
LOST_EVENT = "grasp.lost"


@dataclass(frozen=True)
class GraspLoss:
    """When and why the grasp was lost."""

    t_s: float  # simulation time of the loss (s)
    reason: str  # what showed it, with its figure


def grasp_start(data: Any) -> int | None:
    """The first tick at which every finger's measured force exceeds CONTACT x F_r."""
    n = data.count
    if n == 0:
        return None
    touching = data.force[:n] > CONTACT * np.maximum(data.force_ref[:n], 1e-3)
    every = np.all(touching, axis=1)
    return int(np.argmax(every)) if every.any() else None


def _first_run(mask: np.ndarray, length: int) -> int | None:
    """Index of the first run of at least `length` consecutive True values (None: none)."""
    if length <= 1:
        hit = np.flatnonzero(mask)
        return int(hit[0]) if hit.size else None
    edges = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    long = np.flatnonzero(ends - starts >= length)
    return int(starts[long[0]]) if long.size else None


def grasp_loss(
    data: Any, events: list[Any], claim: GraspHeldClaim | None = None
) -> GraspLoss | None:
    """The grasp's loss (None: held to the end); `data` is a History or a LogData."""
    claim = claim or GraspHeldClaim()
    for e in events:
        if e.name == LOST_EVENT:  # the loop's own verdict (pipeline/truth.py): since when
            since = float(e.values.get("since_s", e.t_s))
            return GraspLoss(since, f"{LOST_EVENT} event: {e.values.get('message', '')}")
    n = data.count
    # a SAFE_STOP releases the grip on purpose: judge the run before it (as metrics do)
    stops = [e.t_s for e in events if e.name == "safety.safe_stop"]
    if stops and n:
        n = int(np.searchsorted(data.t_ns[:n] / 1e9, min(stops) - 1e-12, side="left"))
    t = data.t_s[:n]
    k0 = grasp_start(data)
    if k0 is not None and k0 >= n:  # first contact only after the stop
        k0 = None
    if k0 is None:
        return GraspLoss(float(t[-1]) if n else 0.0, "the fingers never all touched the object")
    # a support carries the object until it is withdrawn: a finger's loss of contact before
    # that (a bounce off the supported block) is no loss of the grasp
    withdrawn = [e.t_s for e in events if e.name == "withdraw_support"]
    if withdrawn:
        k0 = max(k0, int(np.searchsorted(t, min(withdrawn) - 1e-12, side="left")))
        if k0 >= n:
            return None  # stopped or ended before the grasp had to hold the object
    true = np.array(data.force_true[k0:n], dtype=float)
    unknown = ~np.isfinite(true)
    true[unknown] = data.force[k0:n][unknown]
    fref = np.maximum(data.force_ref[k0:n], 1e-3)
    dt = float(t[1] - t[0]) if n > 1 else 1.0
    ticks = max(1, int(round(claim.lost_for_s / dt)))
    near_zero = np.any(true < claim.lost_force_fraction * fref, axis=1)
    k_force = _first_run(near_zero, ticks)
    z = data.object[k0:n, 2]
    k_drop = None
    if np.isfinite(z).all():
        drop = z[0] - z
        over = np.flatnonzero(drop > claim.max_drop_m)
        k_drop = int(over[0]) if over.size else None
    if k_force is None and k_drop is None:
        return None
    if k_drop is None or (k_force is not None and k_force <= k_drop):
        i = int(np.argmax(true[k_force] / fref[k_force] < claim.lost_force_fraction))
        name = data.robot_names[i]
        return GraspLoss(
            float(t[k0 + k_force]),
            f"{name}'s true force below {claim.lost_force_fraction * 100:.0f} % of F_r "
            f"for {claim.lost_for_s:.2f} s",
        )
    return GraspLoss(
        float(t[k0 + k_drop]),
        f"the object dropped {float(np.max(z[0] - z)) * 1e3:.1f} mm "
        f"(more than {claim.max_drop_m * 1e3:.1f} mm)",
    )
