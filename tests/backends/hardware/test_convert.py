"""Units on the wire: encoder counts, ADC counts and per-mille torques against hand values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopgrasp.backends.hardware import convert
from coopgrasp.config.components import SerialDriverConfig
from coopgrasp.core.errors import BuildError


def _scaling(**kw) -> convert.Scaling:
    cfg = SerialDriverConfig(type="serial", port="/dev/null", **kw)
    return convert.scaling(cfg, np.array([0.5, -1.0]), np.array([2.0, 1.0]), ("d",))


def test_encoder_counts_follow_resolution_gear_direction_and_zero() -> None:
    s = _scaling(counts_per_rev=4000, gear_ratio=[19, 1], direction=[1, -1])
    # one joint turn = 4000 * 19 counts on joint 0; joint 1 counts backwards
    q = convert.counts_to_rad(s, (76000, 1000))
    assert q[0] == pytest.approx(0.5 + 2 * math.pi)
    assert q[1] == pytest.approx(-1.0 - 2 * math.pi / 4)
    assert convert.rad_to_counts(s, q) == [76000, 1000]
    rng = np.random.default_rng(1)
    for _ in range(100):
        counts = rng.integers(-(2**31), 2**31 - 1, 2)
        assert convert.rad_to_counts(s, convert.counts_to_rad(s, counts)) == counts.tolist()


def test_two_point_force_calibration_and_adc_clipping() -> None:
    s = _scaling(adc_bits=12, force_calibration={"adc_counts": [100, 2100], "force_n": [0, 20]})
    assert s.adc_max == 4095
    assert convert.adc_to_force(s, 100) == pytest.approx(0.0)
    assert convert.adc_to_force(s, 1100) == pytest.approx(10.0)
    assert convert.force_to_adc(s, 10.0) == 1100
    assert convert.force_to_adc(s, -5.0) == 0  # below the converter's range
    assert convert.force_to_adc(s, 1e6) == 4095
    assert convert.force_to_adc(s, math.nan) == 4095
    assert s.force_range_n == pytest.approx((4095 - 100) * 0.01)


def test_torque_commands_are_per_mille_of_full_scale_and_clipped() -> None:
    s = _scaling()  # full scale = the efforts 2.0 and 1.0 N*m
    assert convert.torque_to_command(s, np.array([1.0, -0.25])) == [500, -250]
    assert convert.torque_to_command(s, np.array([5.0, -3.0])) == [1000, -1000]
    assert convert.command_to_torque(s, (500, -250)).tolist() == [1.0, -0.25]


def test_a_per_joint_list_of_the_wrong_length_is_located() -> None:
    with pytest.raises(BuildError) as err:
        _scaling(gear_ratio=[1, 2, 3])
    assert err.value.path == ("d", "gear_ratio") and "give 2 values" in err.value.message
