"""Units on the wire and back: encoder counts <-> rad, ADC counts <-> N, torque <-> per mille.

The host driver and the device emulator both use these, so the two sides agree by
construction; a firmware author finds the same formulas in docs/hardware-protocol.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopgrasp.config.components import SerialDriverConfig
from coopgrasp.core.errors import BuildError

#: A command of +-1000 per mille is the driver's full scale.
COMMAND_FULL_SCALE = 1000


@dataclass(frozen=True)
class Scaling:
    """One robot's conversion constants (arrays are per actuated joint)."""

    rad_per_count: np.ndarray  # direction * 2 pi / (counts_per_rev * gear_ratio)
    zero_rad: np.ndarray  # joint angle at count 0
    torque_full_scale_nm: np.ndarray  # joint torque at command +1000
    adc_max: int  # largest ADC reading (2**bits - 1)
    newton_per_count: float  # slope of the two-point force calibration
    force_offset_n: float  # force at ADC count 0

    @property
    def force_range_n(self) -> float:
        """The force the ADC's full scale stands for (N)."""
        return self.force_offset_n + self.newton_per_count * self.adc_max


def scaling(
    config: SerialDriverConfig,
    home_rad: np.ndarray,
    effort_nm: np.ndarray,
    path: tuple[str | int, ...] = (),
) -> Scaling:
    """The constants of one driver (`path` locates the driver config in errors)."""
    n = home_rad.size

    def per_joint(name: str, default: np.ndarray) -> np.ndarray:
        values = getattr(config, name)  # getattr-ok: a config field by name
        if values is None:
            return default.astype(float)
        if len(values) != n:
            raise BuildError((*path, name), f"give {n} values (one per actuated joint)")
        return np.asarray(values, float)

    gear = per_joint("gear_ratio", np.ones(n))
    direction = per_joint("direction", np.ones(n))
    zero = per_joint("zero_rad", home_rad)
    full = per_joint("torque_full_scale_nm", effort_nm)
    if np.any(full <= 0):
        raise BuildError((*path, "torque_full_scale_nm"), "full-scale torques must be > 0")
    cal = config.force_calibration
    (a0, a1), (f0, f1) = cal.adc_counts, cal.force_n
    slope = (f1 - f0) / (a1 - a0)
    return Scaling(
        rad_per_count=direction * 2.0 * math.pi / (config.counts_per_rev * gear),
        zero_rad=zero,
        torque_full_scale_nm=full,
        adc_max=(1 << config.adc_bits) - 1,
        newton_per_count=slope,
        force_offset_n=f0 - slope * a0,
    )


def counts_to_rad(s: Scaling, counts: tuple[int, ...] | np.ndarray) -> np.ndarray:
    """Joint angles (rad) from encoder counts."""
    return s.zero_rad + np.asarray(counts, float) * s.rad_per_count


def rad_to_counts(s: Scaling, q_rad: np.ndarray) -> list[int]:
    """Encoder counts (what a device reports) for joint angles (rad), to the nearest (half to
    even, as numpy's rint)."""
    # Python floats: for a few joints numpy's cost per call is most of the work
    zero, per_count = s.zero_rad.tolist(), s.rad_per_count.tolist()
    q = np.asarray(q_rad).tolist()
    return [round((a - z) / r) for a, z, r in zip(q, zero, per_count, strict=True)]


def adc_to_force(s: Scaling, adc: int) -> float:
    """Force (N) from a raw ADC reading, by the two-point calibration."""
    return s.force_offset_n + s.newton_per_count * adc


def force_to_adc(s: Scaling, force_n: float) -> int:
    """The ADC reading (clipped to the converter's range) a force produces."""
    if not math.isfinite(force_n):
        return s.adc_max
    counts = round((force_n - s.force_offset_n) / s.newton_per_count)
    return max(0, min(s.adc_max, counts))


def torque_to_command(s: Scaling, tau_nm: np.ndarray) -> list[int]:
    """Per-mille commands for joint torques (N*m), clipped to +-full scale."""
    per_mille = np.clip(
        np.rint(np.asarray(tau_nm) / s.torque_full_scale_nm * COMMAND_FULL_SCALE),
        -COMMAND_FULL_SCALE,
        COMMAND_FULL_SCALE,
    )
    return [int(v) for v in per_mille]


def command_to_torque(s: Scaling, values: tuple[int, ...]) -> np.ndarray:
    """Joint torques (N*m) for per-mille commands."""
    return np.asarray(values, float) * s.torque_full_scale_nm / COMMAND_FULL_SCALE
