"""The FlexiForce A201 model: saturation, quantisation, low-pass cut-off, seeded noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopgrasp.config.components import FlexiforceA201Config
from coopgrasp.core.setup import ComponentContext
from coopgrasp.sensors.flexiforce import FlexiforceA201

DT = 0.001
CLEAN = dict(
    linearity_error_fs=0.0,
    hysteresis_fs=0.0,
    drift_per_decade=0.0,
    noise_n=0.0,
    repeatability_fs=0.0,
    unit_spread_fraction=0.0,
)


def sensor(seed: int = 0, **kw) -> FlexiforceA201:
    cfg = FlexiforceA201Config(type="flexiforce_a201", **kw)
    return FlexiforceA201(cfg, ComponentContext("r", ("sensor",), DT, np.random.default_rng(seed)))


def settle(s: FlexiforceA201, force: float, ticks: int = 2000) -> float:
    out = 0.0
    for k in range(ticks):
        out = s.read(k * DT, force)
    return out


def test_saturates_at_the_rated_range() -> None:
    s = sensor(**CLEAN, range_n=100.0)
    assert settle(s, 250.0) == pytest.approx(100.0)
    s = sensor(**CLEAN, range_n=100.0, full_scale_n=10.0)  # the ADC clips first
    assert settle(s, 50.0) == pytest.approx(10.0)
    assert settle(sensor(**CLEAN), -3.0) == 0.0  # an FSR only feels compression


def test_quantisation_step_is_one_adc_count() -> None:
    s = sensor(**CLEAN, full_scale_n=10.0, adc_bits=10)
    lsb = 10.0 / (2**10 - 1)
    readings = {round(settle(s, f), 12) for f in np.linspace(1.0, 1.2, 57)}
    steps = np.diff(sorted(readings))
    assert steps == pytest.approx(np.full(steps.size, lsb))
    assert all(abs(r / lsb - round(r / lsb)) < 1e-9 for r in readings)


@pytest.mark.parametrize("cutoff", [5.0, 30.0])
def test_low_pass_has_the_configured_cut_off(cutoff: float) -> None:
    s = sensor(**CLEAN, full_scale_n=10.0, adc_bits=24, cutoff_hz=cutoff)
    ys = np.array([s.read(k * DT, 5.0) for k in range(3000)])
    # a first-order step response is 1 - exp(-t / RC): fit RC from log(1 - y / y_final)
    t = (np.arange(ys.size) + 1) * DT
    rest = 1.0 - ys / 5.0
    use = rest > 0.02
    slope = np.polyfit(t[use], np.log(rest[use]), 1)[0]
    measured_hz = -slope / (2 * math.pi)
    assert measured_hz == pytest.approx(cutoff, rel=0.02)


def test_same_seed_same_noise_other_seed_other_noise() -> None:
    def trace(seed: int) -> np.ndarray:
        s = sensor(seed, full_scale_n=10.0, adc_bits=16, noise_n=0.05)
        return np.array([s.read(k * DT, 1.0) for k in range(500)])

    assert np.array_equal(trace(3), trace(3))
    assert not np.array_equal(trace(3), trace(4))
    s = sensor(3, full_scale_n=10.0, adc_bits=16, noise_n=0.05)
    a = [s.read(k * DT, 1.0) for k in range(100)]
    s.reset()
    assert a == [s.read(k * DT, 1.0) for k in range(100)]  # reset restarts the sequence


def test_data_sheet_errors_have_the_documented_size() -> None:
    lin = sensor(**{**CLEAN, "linearity_error_fs": 0.03}, adc_bits=24)
    assert settle(lin, 50.0) - 50.0 == pytest.approx(3.0, rel=1e-3)  # the bow's peak: 3 % FS
    drift = sensor(**{**CLEAN, "drift_per_decade": 0.05}, adc_bits=24)
    r = [drift.read(k * DT, 20.0) for k in range(9999)]  # ~10 s under load
    assert r[-1] / 20.0 == pytest.approx(1 + 0.05 * math.log10(1 + 9.999), rel=1e-3)
    hyst = sensor(**{**CLEAN, "hysteresis_fs": 0.045}, adc_bits=24)
    up = settle(hyst, 10.0)
    for f in np.linspace(10, 30, 200):  # load up, then come back down to 10 N
        hyst.read(0, f)
    for f in np.linspace(30, 10, 200):
        hyst.read(0, f)
    down = settle(hyst, 10.0, 500)
    assert down - up == pytest.approx(10.0 * 0.045, rel=0.05)


def test_hysteresis_lags_as_the_data_sheet_defines_it() -> None:
    """The data sheet's hysteresis is the gap between the loading and the unloading curve of
    the same element; the loop lags (a viscoelastic element): at the same force the reading on
    the way up is below the reading on the way down."""
    s = sensor(**{**CLEAN, "hysteresis_fs": 0.045}, adc_bits=24, cutoff_hz=1e6)
    rising = [s.read(0, f) for f in np.linspace(0.0, 4.0, 401)]
    falling = [s.read(0, f) for f in np.linspace(4.0, 0.0, 401)][::-1]
    at_2n = 200  # both lists are indexed by the same force grid
    assert rising[at_2n] < 2.0 < falling[at_2n]
    assert falling[at_2n] - rising[at_2n] == pytest.approx(2.0 * 0.045, rel=1e-3)


CAL = {"procedure": {"loads_n": [0.5, 1.0, 1.5, 2.0], "hold_s": 10.0, "degree": 2}}


def _held(s: FlexiforceA201, force: float, ticks: int) -> np.ndarray:
    """Readings under a force approached from above (as a grasp settles after its overshoot)."""
    for k in range(300):
        s.read(k * DT, force * (1.5 - 0.5 * k / 299))
    return np.array([s.read(k * DT, force) for k in range(ticks)])


def test_calibration_keeps_the_data_sheet_errors_and_removes_their_bias() -> None:
    raw = sensor(1, full_scale_n=10.0)
    cal = sensor(1, full_scale_n=10.0, calibration=CAL)
    # the element is the same: the data sheet's error sizes are the defaults in both
    assert raw.params == cal.params
    assert (raw.params.linearity, raw.params.hysteresis, raw.params.drift) == (0.03, 0.045, 0.05)
    biased = _held(raw, 1.0, 10000)[-2000:].mean()
    fixed = _held(cal, 1.0, 10000)[-2000:].mean()
    assert biased > 1.15  # the bow (+12 %), drift and the unloading branch, uncorrected
    # what calibration cannot remove: half the hysteresis gap (the loop's middle was fitted),
    # the drift away from hold_s, the noise and one ADC count
    assert fixed == pytest.approx(1.0, abs=0.03)
    assert abs(fixed - 1.0) < (biased - 1.0) / 5


def test_calibration_is_the_labs_procedure_on_its_own_noise() -> None:
    a = sensor(4, full_scale_n=10.0, calibration=CAL)
    b = sensor(4, full_scale_n=10.0, calibration=CAL)
    assert a.calibration == b.calibration  # reproducible from the seed
    assert a.calibration.loads_n == (0.5, 1.0, 1.5, 2.0)
    # the fitted points: the raw readings sit above the loads (the bow), the fit maps them back
    assert all(r > w for r, w in zip(a.calibration.readings_n, a.calibration.loads_n, strict=True))
    # the run's noise stream is untouched by the calibration: the same draws as without it
    raw = sensor(4, full_scale_n=10.0)
    assert [a._next_noise() for _ in range(5)] == [raw._next_noise() for _ in range(5)]
    # re-zeroed: the unloaded reading moved nothing over the procedure (no offset), and the
    # unloaded sensor reads the fit's own value at zero, a few hundredths of a newton (the fit
    # is made near the working force; a tare there would bias the working force instead)
    assert abs(a.calibration.offset_n) < 0.01
    zero = np.mean([a.read(k * DT, 0.0) for k in range(500)])
    assert zero == pytest.approx(a.calibration.coefficients[0] - a.calibration.offset_n)
    assert abs(zero) < 0.05


def test_calibration_config_names_the_mistake() -> None:
    with pytest.raises(ValueError, match="positive"):
        FlexiforceA201Config(
            type="flexiforce_a201", calibration={"procedure": {"loads_n": [0.0, 1.0, 2.0]}}
        )
    with pytest.raises(ValueError, match="more than 2 loads"):
        FlexiforceA201Config(
            type="flexiforce_a201", calibration={"procedure": {"loads_n": [1.0, 2.0]}}
        )


def test_latency_delays_the_reading_by_whole_ticks() -> None:
    s = sensor(**CLEAN, adc_bits=24, cutoff_hz=1e6, latency_s=0.003)
    out = [s.read(k * DT, 0.0 if k < 10 else 5.0) for k in range(20)]
    assert out[12] == 0.0 and out[13] == pytest.approx(5.0, rel=1e-6)


@pytest.mark.parametrize("rate_hz", [100.0, 1000.0, 10_000.0])
@pytest.mark.parametrize("latency_s", [1e7, 1e3, 11.0])
def test_a_latency_line_longer_than_the_bound_is_a_located_error(rate_hz, latency_s) -> None:
    """The line holds one reading per control period: latency_s: 1e7 would ask for 10^10."""
    from coopgrasp.core.errors import BuildError
    from coopgrasp.sensors.flexiforce import MAX_LATENCY_SAMPLES

    cfg = FlexiforceA201Config(type="flexiforce_a201", latency_s=latency_s)
    ctx = ComponentContext("a", ("robots", "a", "sensor"), 1.0 / rate_hz, np.random.default_rng(0))
    if round(latency_s * rate_hz) <= MAX_LATENCY_SAMPLES:
        assert len(FlexiforceA201(cfg, ctx).line) == round(latency_s * rate_hz)
        return
    with pytest.raises(BuildError) as info:
        FlexiforceA201(cfg, ctx)
    assert info.value.path == ("robots", "a", "sensor", "latency_s")
    assert (
        f"{latency_s:g} s" in info.value.message and str(MAX_LATENCY_SAMPLES) in info.value.message
    )


def test_the_latency_bound_is_reported_at_the_yaml_value(tmp_path) -> None:
    from coopgrasp.builtins import default_registries
    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build
    from tests.conftest import ROOT

    registries = default_registries(plugins=False)
    loaded = load_experiment(
        ROOT / "experiments" / "stable_grasp.yaml",
        registries,
        ["robots.parallel.sensor.latency_s=1e7"],
    )
    with pytest.raises(ConfigError) as info:
        build(loaded, registries, connect=False)
    assert str(info.value).startswith("<--set>:1:34: error: robots.parallel.sensor.latency_s: ")
