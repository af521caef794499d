"""The calibration as a lab runs it (issue 24, item 1): the procedure's steps, its independence
of the run it calibrates for, the on-disk cache, the vectorised holds, an inline fit, and the
calibrated full scale the supervisor's saturation check uses (item 6)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopgrasp.config.components import CalibrationProcedureConfig, FlexiforceA201Config
from coopgrasp.core.setup import ComponentContext, component_rng
from coopgrasp.sensors import calibration as cal_mod
from coopgrasp.sensors.calibration import calibrated, lab_seconds, steps
from coopgrasp.sensors.flexiforce import (
    FlexiforceA201,
    FlexiState,
    flexiforce_hold,
    flexiforce_step,
)

PROC = {"loads_n": [0.5, 1.0, 1.5, 2.0], "hold_s": 20.0, "degree": 2}


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    """Each test its own, empty calibration cache."""
    monkeypatch.setenv("COOPGRASP_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "calibrations"


def sensor(seed: int = 7, dt_s: float = 0.001, **kw) -> FlexiforceA201:
    kw.setdefault("calibration", {"procedure": PROC})
    kw.setdefault("full_scale_n", 15.0)
    cfg = FlexiforceA201Config(type="flexiforce_a201", **kw)
    ctx = ComponentContext("r", ("robots", "r", "sensor"), dt_s, component_rng(seed, "r", "sensor"))
    return FlexiforceA201(cfg, ctx)


def test_the_steps_are_the_labs() -> None:
    """Conditioning at 110 % of the largest load, then each load pressed on its own from below
    (ascending) and from above (descending, from the conditioning peak), unloaded between."""
    proc = CalibrationProcedureConfig(**PROC)
    s = steps(proc)
    assert [x.load_n for x in s[:8]] == [2.2, 0.0] * 4  # conditioning
    ups = [x.load_n for x in s if x.read == "up"]
    downs = [x.load_n for x in s if x.read == "down"]
    assert ups == [0.5, 1.0, 1.5, 2.0] and downs == [2.0, 1.5, 1.0, 0.5]
    for k, x in enumerate(s):
        if x.read == "up":
            assert s[k - 1].load_n == 0.0 and s[k + 1].load_n == 0.0
        if x.read == "down":
            assert s[k - 1].load_n == pytest.approx(2.2) and s[k + 1].load_n == 0.0
        if x.read in ("up", "down"):
            assert x.hold_s == 20.0
    assert [x.read for x in s].count("base") == 1 and s[-1].read == "zero"
    assert lab_seconds(proc) == pytest.approx(sum(1.0 + x.hold_s for x in s))


@pytest.mark.parametrize("dt_s", [0.0005, 0.002])
def test_the_run_never_enters_the_calibration(dt_s: float) -> None:
    """The procedure runs at its own sample rate: a run at another control rate (or of another
    length: nothing of it reaches the sensor) gets the same calibration."""
    assert sensor(dt_s=dt_s).calibration == sensor(dt_s=0.001).calibration


def test_the_simulated_calibration_is_cached_by_its_inputs(cache) -> None:
    a = sensor(seed=7)
    files = sorted(cache.glob("*.json"))
    assert len(files) == 1
    stored = json.loads(files[0].read_text())
    assert tuple(stored["coefficients"]) == a.calibration.coefficients
    # the same inputs read the file: what it holds is what the next build uses
    stored["coefficients"][0] += 0.125
    files[0].write_text(json.dumps(stored))
    assert sensor(seed=7).calibration.coefficients[0] == a.calibration.coefficients[0] + 0.125
    # another seed, another procedure, another element: other keys, other calibrations
    b = sensor(seed=8)
    c = sensor(calibration={"procedure": {**PROC, "hold_s": 10.0}})
    d = sensor(noise_n=0.01)
    assert len(set(cache.glob("*.json"))) == 4
    assert len({a.calibration, b.calibration, c.calibration, d.calibration}) == 4
    # a damaged file is recomputed, never an error
    files[0].write_text("{not json")
    assert sensor(seed=7).calibration == a.calibration


def test_an_unwritable_cache_still_calibrates(tmp_path, monkeypatch) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("COOPGRASP_CACHE_DIR", str(blocker))  # a file where a folder should be
    a = sensor()
    monkeypatch.setenv("COOPGRASP_CACHE_DIR", str(tmp_path / "ok"))
    assert a.calibration == sensor().calibration


@settings(max_examples=40, deadline=None)
@given(
    force=st.floats(0.0, 12.0),
    start=st.floats(0.0, 12.0),
    n=st.integers(1, 400),
    rate_hz=st.sampled_from([50.0, 100.0, 1000.0]),
    seed=st.integers(0, 2**31),
)
def test_a_vectorised_hold_is_the_stepped_model(force, start, n, rate_hz, seed) -> None:
    """The bench's constant loads, vectorised, equal stepping the model sample by sample (a
    24-bit ADC, so a count's edge is never within rounding of a reading)."""
    cfg = FlexiforceA201Config(type="flexiforce_a201", full_scale_n=15.0, adc_bits=24)
    p = FlexiforceA201(cfg, ComponentContext("r", (), 0.001, np.random.default_rng(0))).params
    dt = 1.0 / rate_hz
    s = FlexiState()
    for k in range(30):  # a loading history: hysteresis, drift and filter state not at zero
        _, _, s = flexiforce_step(p, s, start * k / 29, 0.0, dt)
    noise = np.random.default_rng(seed).standard_normal(n)
    got, s_vec = flexiforce_hold(p, s, force, noise, dt)
    want = np.empty(n)
    for k in range(n):
        want[k], _, s = flexiforce_step(p, s, force, float(noise[k]), dt)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tuple(s_vec), tuple(s), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("seed", "repeatability"), [(7, 0.0), (8, 0.0), (7, 0.025), (9, 0.025)])
def test_calibrated_at_its_hold_the_sensor_reads_the_loop_middle(seed, repeatability) -> None:
    """Held as long as the procedure holds, a load approached from below reads low and from
    above high by about half the hysteresis (4.5 % / 2); their mean is the load, up to the
    repeatability between the calibration's session and the run's (the unit's own
    sensitivity, 5 % off nominal, the calibration removes)."""
    s = sensor(seed=seed, repeatability_fs=repeatability, unit_spread_fraction=0.05)

    def held(start: float) -> float:
        s.reset()
        for k in range(500):
            s.read(k * 0.001, start + (1.0 - start) * k / 499)
        return float(np.mean([s.read(0.0, 1.0) for _ in range(20_500)][-1000:]))

    below, above = held(0.5), held(1.5)
    assert above - below == pytest.approx(0.045, abs=0.01)
    assert 0.5 * (below + above) == pytest.approx(1.0, abs=0.01 + repeatability)


def test_units_and_sessions_differ_by_the_data_sheets_spread() -> None:
    """Each sensor's sensitivity is its own (drawn from the run's seed and its name); the run's
    session and the calibration's differ by at most the repeatability."""
    gains = [sensor(seed=k, calibration=None).params.gain for k in range(40)]
    assert len(set(gains)) == 40 and max(gains) - min(gains) > 0.05
    assert all(abs(g - 1.0) <= 0.05 * (1 + 0.0125) + 0.0125 for g in gains)
    assert sensor(seed=3, calibration=None).params == sensor(seed=3, calibration=None).params
    same = sensor(seed=3, calibration=None, unit_spread_fraction=0.0, repeatability_fs=0.0)
    assert same.params.gain == 1.0


def test_the_drift_memory_decays_unloaded_instead_of_resetting() -> None:
    """One 0 N sample after 20 s under load leaves the drift where it was (it used to reset
    the time under load to zero); unloaded for drift_recovery_s it has decayed by 1/e."""
    s = sensor(calibration=None)
    for _ in range(20_000):
        s.read(0.0, 1.0)
    before = s.state.loaded_s
    s.read(0.0, 0.0)
    assert s.state.loaded_s == pytest.approx(before, rel=1e-4)
    for _ in range(int(s.params.recovery_s / 0.001) - 1):
        s.read(0.0, 0.0)
    assert s.state.loaded_s == pytest.approx(before / np.e, rel=1e-3)


def test_an_inline_fit_is_used_as_it_is() -> None:
    fit = {"coefficients": [0.02, 0.8, 0.01], "offset_n": 0.004}
    s = sensor(calibration={"procedure": PROC, "fit": fit})
    assert s.calibration.coefficients == (0.02, 0.8, 0.01) and s.calibration.offset_n == 0.004
    assert calibrated(s.calibration, 1.0) == pytest.approx(0.02 + 0.8 + 0.01 - 0.004)


def test_the_calibrated_full_scale_is_where_the_calibrated_reading_saturates() -> None:
    """The supervisor's saturation limit follows the reading the controller sees (issue 24:
    the calibrated reading stopped at 8.33 N while the limit sat at 0.95 x 10 N)."""
    s = sensor()
    top = max(s.read(k * 0.001, 60.0) for k in range(300))
    assert s.range_n == pytest.approx(top, rel=1e-12)
    assert s.range_n != s.params.full_scale_n
    assert sensor(calibration=None).range_n == 15.0


def test_the_procedure_costs_a_few_thousand_model_steps(monkeypatch) -> None:
    """The procedure steps the model only on its ramps (the holds are vectorised): a bound on
    work, not on time. Counted, the 258 s procedure at 100 Hz steps about 3 000 samples."""
    import coopgrasp.sensors.flexiforce as ff

    calls = []
    real = ff.flexiforce_step

    def counting(*args):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(ff, "flexiforce_step", counting)
    s = sensor()
    proc = CalibrationProcedureConfig(**PROC)
    samples = lab_seconds(proc) * proc.sample_hz
    assert s.calibration is not None and len(calls) < samples / 5
    assert cal_mod.cache_dir().exists()


# --- the full scale against the supervisor's limit (issue 24, item 6) ----------------------------

SIM = """name: fs
duration_s: 1
backend: {type: ideal}
object: {position_m: [0, 0, 0]}
robots:
  left:
    approach_axis: [1, 0, 0]
    sensor:
      type: flexiforce_a201
      full_scale_n: FS
      calibration: {procedure: {loads_n: [0.5, 1.0, 1.5, 2.0], hold_s: 20.0}}
    controller: {type: optimal_admittance, gamma: 0.001}
    trajectory: {type: waypoints, points: [{t_s: 0, position_m: [-0.03, 0, 0]}]}
SAFETY
"""


@pytest.mark.parametrize(
    ("safety", "where"),
    [("safety: {max_force_n: 10.0}", "safety"), ("", "safety")],
)
def test_validate_refuses_a_full_scale_below_the_force_limit(write, cli, safety, where) -> None:
    """Calibrated, a 10 N op-amp full scale reads at most ~10.6 N x 0.8: the 10 N limit could
    never be seen. validate names both numbers and where each is set, at the full scale's line."""
    from tests.conftest import error_lines

    bad = write("fs.yaml", SIM.replace("FS", "10.0").replace("SAFETY", safety))
    done = cli("validate", bad)
    assert done.returncode == 2, done.stderr
    (line,) = error_lines(done.stderr)
    assert line.startswith(f"{bad}:10:")  # the full_scale_n line
    assert "robots.left.sensor.full_scale_n" in line
    assert f"{where}.max_force_n = 10 N" in line and "full_scale_n 10 N" in line
    calibrated_fs = float(re.search(r"calibrated full scale is ([0-9.]+) N", line)[1])
    assert 7.0 < calibrated_fs < 10.0
    good = write("fs2.yaml", SIM.replace("FS", "15.0").replace("SAFETY", safety))
    assert cli("validate", good).returncode == 0


def test_a_robots_own_limit_is_named_where_it_is_set(write, registries) -> None:
    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build

    text = SIM.replace("FS", "15.0").replace("SAFETY", "")
    text = text.replace("    approach_axis", "    safety: {max_force_n: 20.0}\n    approach_axis")
    with pytest.raises(ConfigError) as info:
        build(load_experiment(write("own.yaml", text), registries), registries)
    assert "robots.left.safety.max_force_n = 20 N" in str(info.value)


def test_a_hardware_channel_below_the_limit_is_refused_at_its_driver(registries) -> None:
    """On hardware the robot's own sensor reads what its driver's two-point calibration gives
    the top ADC count: an 8 N top under a 10 N limit is refused there."""
    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build
    from tests.backends.hardware.conftest import HW

    over = [
        f"robots.{r}.driver.force_calibration.force_n=[0.0, 8.0]" for r in ("parallel", "serial")
    ]
    with pytest.raises(ConfigError) as info:
        build(load_experiment(HW, registries, overrides=over), registries, connect=False)
    text = str(info.value)
    assert "driver.force_calibration" in text and "8 N" in text and "max_force_n = 10 N" in text
    build(load_experiment(HW, registries), registries, connect=False).backend.close()
