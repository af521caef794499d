"""Run metrics from a run's arrays: the live `History` or a log read back (`LogData`).

Both carry the same fields (t_s, force, force_ref, force_true, object, separation, robot_names),
so `coopgrasp run` and `coopgrasp report` compute the same numbers the same way.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

BAND = 0.05  # settling band: +-5 % of F_r
CONTACT = 0.1  # a finger touches when its measured force exceeds 10 % of F_r (above sensor noise)
PERTURBATIONS = ("push_object.start", "set_object_stiffness")


@dataclass(frozen=True)
class ForceMetrics:
    """How one robot's measured force tracked F_r."""

    robot: str
    force_ref_n: float  # F_r at the end of the run
    first_contact_s: float | None  # first tick with the measured force above 10 % of F_r
    settling_time_s: float | None  # time after which |F - F_r| <= 5 % F_r until the first push
    overshoot_percent: float | None  # peak F above F_r before the first push, in % of F_r
    # (None: F_r = 0, where a percentage of it means nothing)
    steady_state_error_n: float  # mean(F - F_r) over the steady window
    steady_state_rms_n: float  # RMS(F - F_r) over the steady window
    peak_force_n: float  # maximum measured force of the whole run
    final_force_n: float  # measured force at the last tick
    final_true_force_n: float  # true force at the last tick (simulation)
    recovery_s: list[float | None] = field(default_factory=list)  # after each perturbation


@dataclass(frozen=True)
class RunMetrics:
    """Per-robot force metrics and the grasp as a whole."""

    forces: list[ForceMetrics]
    steady_window_s: tuple[float, float]  # where the steady-state numbers come from
    final_separation_m: float | None  # H at the end
    min_separation_m: float | None  # min H while every finger touches
    mean_separation_m: float | None  # mean H while every finger touches
    max_separation_in_hold_m: float | None  # max H while holding (after the support is gone)
    width_m: float | None  # W
    slip_m: float  # drop of the object along gravity since the support went (or the start)
    object_displacement_m: float  # |object end - object start|
    grasp_held: bool  # never lost (analysis/grasp.py: the project's one judgement)
    grasp_lost_s: float | None  # when it was lost (None: held)
    grasp_lost_reason: str  # ... and what showed it
    perturbations_s: list[float] = field(default_factory=list)  # times of pushes etc.
    stopped_s: float | None = None  # a safe stop: every number is of the run before it
    max_tilt_deg: float | None = None  # the largest angle the grasp axis turned from its
    # start (deg; the object's whole rotation where the grasp has no single axis)
    max_spin_deg: float | None = None  # the largest rotation about the grasp axis (deg)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (full precision; `rounded` makes it readable)."""
        return asdict(self)


#: decimals that mean something, by the unit suffix of a field name (the project's naming):
#: forces to 0.1 mN (a 10-bit ADC on a 10 N full scale resolves 10 mN), lengths to 1 µm,
#: percentages to 0.1 %; times are rounded to the control period (`tick_decimals`)
DECIMALS = {"_n": 4, "_m": 6, "_mm": 3, "_percent": 1}


def tick_decimals(dt_s: float) -> int:
    """Decimals of a time that is a whole number of control periods: 3 at 1 kHz or 500 Hz."""
    import math

    return max(0, math.ceil(-math.log10(dt_s) - 1e-9)) if dt_s > 0 else 6


def rounded(value: Any, dt_s: float, key: str = "") -> Any:
    """A JSON-ready structure with each number rounded to what its field's unit resolves."""
    if isinstance(value, dict):
        return {k: rounded(v, dt_s, k) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [rounded(v, dt_s, key) for v in value]
    if isinstance(value, float) and np.isfinite(value):
        if key.endswith("_s"):
            return round(value, tick_decimals(dt_s))
        for suffix, digits in DECIMALS.items():
            if key.endswith(suffix):
                return round(value, digits)
    return value


def tilt_deg(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation angle (deg) of each orientation relative to the first one (unit quaternions
    x, y, z, w in the world frame)."""
    q0 = quat_xyzw[0]
    # the relative rotation's w: the 4-D dot product of the two unit quaternions
    w = np.abs(quat_xyzw @ q0)
    return np.degrees(2.0 * np.arccos(np.clip(w, 0.0, 1.0)))


def overshoot_percent(peak_n: float, force_ref_n: float) -> float | None:
    """How far the peak force passed F_r, in % of F_r (0 if it never did); None at F_r <= 0."""
    if not force_ref_n > 0:
        return None
    return max(0.0, (peak_n - force_ref_n) / force_ref_n * 100.0)


def grasp_axis(approaches: Any) -> np.ndarray | None:
    """The grasp's axis (a world unit vector) from the fingers' approach directions: their
    common line when they are collinear (a pinch), the normal of their plane when coplanar
    (three fingers round a cylinder: its axis); None when they span 3-D."""
    a = np.asarray(approaches, float).reshape(-1, 3)
    if not len(a):
        return None
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    _, sv, vt = np.linalg.svd(a)
    rank = int(np.sum(sv > 1e-9 * max(1.0, float(sv[0]))))
    return vt[0] if rank == 1 else vt[2] if rank == 2 else None


def tilt_spin_deg(quat_xyzw: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(tilt, spin) in deg of each orientation relative to the first (unit quaternions x, y,
    z, w in the world frame): how far the body axis that started along `axis` (world) has
    turned, and the rotation about it (the twist of the swing-twist decomposition)."""
    q = np.asarray(quat_xyzw, float)
    v0, w0 = -q[0, :3], q[0, 3]  # the start's inverse (conjugate)
    v, w = q[:, :3], q[:, 3]
    # q_rel = q * q0^-1 (Hamilton product, xyzw)
    rw = w * w0 - v @ v0
    rv = w[:, None] * v0 + w0 * v + np.cross(v, v0)
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    # the axis rotated: u' = u + 2 rw (rv x u) + 2 rv x (rv x u)
    c = np.cross(rv, u)
    turned = u + 2 * rw[:, None] * c + 2 * np.cross(rv, c)
    tilt = np.degrees(np.arccos(np.clip(turned @ u, -1.0, 1.0)))
    spin = np.degrees(2.0 * np.arctan2(np.abs(rv @ u), np.abs(rw)))
    return tilt, spin


def settling_time(t_s: np.ndarray, error: np.ndarray, band: float) -> float | None:
    """First time after which |error| stays within `band` to the end of the arrays (None: never)."""
    if t_s.size == 0:
        return None
    outside = np.flatnonzero(np.abs(error) > band)
    if outside.size == 0:
        return float(t_s[0])
    last = outside[-1]
    return None if last + 1 >= t_s.size else float(t_s[last + 1])


def compute_metrics(
    data: Any, events: list[Any], width_m: float | None, axis: np.ndarray | None = None
) -> RunMetrics:
    """All metrics of one run; `data` is a History or a LogData, `events` its EventRecords,
    `axis` the grasp axis (`grasp_axis`; None: the tilt is the object's whole rotation)."""
    n = data.count
    # a run that safe-stopped is judged by what happened before the stop: the release of
    # the grip (and a stop inside the steady window) says nothing of how the grasp held
    stops = [e.t_s for e in events if e.name == "safety.safe_stop"]
    stopped_s = min(stops) if stops else None
    if stopped_s is not None:
        n = int(np.searchsorted(data.t_ns[:n] / 1e9, stopped_s - 1e-12, side="left"))
    t = data.t_ns[:n] / 1e9  # from the integer tick stamps: 1.817, not 1.8170000000000002
    force = data.force[:n]
    fref = data.force_ref[:n]
    perturb = sorted(e.t_s for e in events if e.name in PERTURBATIONS)
    withdrawn = [e.t_s for e in events if e.name == "withdraw_support"]
    end_s = float(t[-1]) if n else 0.0
    until = perturb[0] if perturb else np.inf
    pre = t < until
    # steady window: the last 2 s before the first perturbation, or of the run
    w_end = min(until, end_s)
    w_start = max(0.0, w_end - 2.0)
    steady = (t >= w_start) & (t <= w_end)
    bounds = [*perturb, np.inf]
    touching = force > CONTACT * np.maximum(fref, 1e-3)
    out = []
    for i, name in enumerate(data.robot_names):
        f = force[:, i]
        fr = float(fref[-1, i]) if n else 0.0
        err = f - fref[:, i]
        band = BAND * max(abs(fr), 1e-9)
        touched = np.flatnonzero(touching[:, i])
        first = float(t[touched[0]]) if touched.size else None
        recovery: list[float | None] = []
        for k, tp in enumerate(perturb):
            seg = (t >= tp) & (t < bounds[k + 1])
            settled = settling_time(t[seg], err[seg], band)
            recovery.append(None if settled is None else settled - tp)
        pre_peak = float(np.max(f[pre])) if pre.any() else 0.0
        out.append(
            ForceMetrics(
                robot=name,
                force_ref_n=fr,
                first_contact_s=first,
                settling_time_s=settling_time(t[pre], err[pre], band),
                overshoot_percent=overshoot_percent(pre_peak, fr),
                steady_state_error_n=float(np.mean(err[steady])) if steady.any() else float("nan"),
                steady_state_rms_n=float(np.sqrt(np.mean(err[steady] ** 2)))
                if steady.any()
                else float("nan"),
                peak_force_n=float(np.max(f)) if n else 0.0,
                final_force_n=float(f[-1]) if n else 0.0,
                final_true_force_n=float(data.force_true[n - 1, i]) if n else 0.0,
                recovery_s=recovery,
            )
        )
    sep = data.separation[:n] if data.separation is not None and width_m is not None else None
    contact = np.all(touching, axis=1)
    hold = t >= (withdrawn[0] if withdrawn else 0.0)
    obj = data.object[:n]
    z0 = float(obj[np.argmax(hold), 2]) if n else 0.0
    slip = max(0.0, z0 - float(np.min(obj[hold, 2]))) if hold.any() else 0.0
    if n and not np.isfinite(obj).all():  # hardware: nobody measures the object
        slip = float("nan")

    from coopgrasp.analysis.grasp import grasp_loss

    loss = grasp_loss(data, events)

    rot: tuple[np.ndarray, np.ndarray | None] | None = None
    if n and data.object_quat is not None:
        quat = data.object_quat[:n]
        rot = (tilt_deg(quat), None) if axis is None else tilt_spin_deg(quat, axis)

    def stat(fn, mask) -> float | None:
        return float(fn(sep[mask])) if sep is not None and mask.any() else None

    return RunMetrics(
        forces=out,
        steady_window_s=(w_start, w_end),
        final_separation_m=float(sep[-1]) if sep is not None and n else None,
        min_separation_m=stat(np.min, contact),
        mean_separation_m=stat(np.mean, contact),
        max_separation_in_hold_m=stat(np.max, contact & hold),
        width_m=width_m,
        slip_m=slip,
        object_displacement_m=float(np.linalg.norm(obj[-1] - obj[0])) if n else 0.0,
        grasp_held=loss is None,
        grasp_lost_s=None if loss is None else loss.t_s,
        grasp_lost_reason="" if loss is None else loss.reason,
        perturbations_s=perturb,
        stopped_s=stopped_s,
        max_tilt_deg=None if rot is None else float(np.max(rot[0])),
        max_spin_deg=None if rot is None or rot[1] is None else float(np.max(rot[1])),
    )
