"""Run metrics computed from the sample buffers (or from a log read back into arrays)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class ForceMetrics:
    """How one robot's measured force tracked F_r."""

    robot: str
    force_ref_n: float  # F_r at the end of the run
    settling_time_s: float | None  # first time after which |F - F_r| <= band until the window end
    steady_state_error_n: float  # mean(F - F_r) over the final window
    steady_state_rms_n: float  # RMS(F - F_r) over the final window
    peak_force_n: float  # maximum measured force
    final_force_n: float  # measured force at the last tick


@dataclass(frozen=True)
class RunMetrics:
    """Per-robot force metrics and the grasp geometry of one run."""

    forces: list[ForceMetrics]
    final_separation_m: float | None  # H at the end
    min_separation_m: float | None  # min H while in contact
    width_m: float | None  # W
    object_displacement_m: float  # |object end - object start|

    def as_dict(self) -> dict:
        """JSON-ready dictionary."""
        return asdict(self)


def settling_time(t_s: np.ndarray, error: np.ndarray, band: float) -> float | None:
    """First time after which |error| stays within `band` to the end of the arrays (None: never)."""
    outside = np.flatnonzero(np.abs(error) > band)
    if outside.size == 0:
        return float(t_s[0]) if t_s.size else None
    last = outside[-1]
    if last + 1 >= t_s.size:
        return None
    return float(t_s[last + 1])


def compute_metrics(
    t_s: np.ndarray,
    names: list[str],
    force: np.ndarray,
    force_ref: np.ndarray,
    separation: np.ndarray | None,
    width_m: float | None,
    object_pos: np.ndarray,
    *,
    band_fraction: float = 0.05,
    settle_until_s: float | None = None,
    final_window_s: float = 1.0,
) -> RunMetrics:
    """Metrics of one run. Settling is judged on [0, settle_until_s) (e.g. up to the first push)."""
    out = []
    until = np.inf if settle_until_s is None else settle_until_s
    pre = t_s < until
    final = t_s >= (t_s[-1] - final_window_s) if t_s.size else t_s.astype(bool)
    for i, name in enumerate(names):
        fr = force_ref[:, i]
        err = force[:, i] - fr
        band = band_fraction * max(abs(float(fr[-1])), 1e-9)
        out.append(
            ForceMetrics(
                robot=name,
                force_ref_n=float(fr[-1]),
                settling_time_s=settling_time(t_s[pre], err[pre], band),
                steady_state_error_n=float(np.mean(err[final])),
                steady_state_rms_n=float(np.sqrt(np.mean(err[final] ** 2))),
                peak_force_n=float(np.max(force[:, i])),
                final_force_n=float(force[-1, i]),
            )
        )
    sep_final = sep_min = None
    if separation is not None and separation.size:
        sep_final = float(separation[-1])
        contact = np.all(force > 0, axis=1)
        sep_min = float(np.min(separation[contact])) if contact.any() else None
    disp = float(np.linalg.norm(object_pos[-1] - object_pos[0])) if len(object_pos) else 0.0
    return RunMetrics(out, sep_final, sep_min, width_m, disp)
