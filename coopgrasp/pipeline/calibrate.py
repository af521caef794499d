"""`coopgrasp calibrate EXPERIMENT --robot NAME`: the lab's calibration procedure of one robot's
force channel (robots.NAME.sensor.calibration.procedure), on the sensor model in simulation or
at the bench on hardware (a person places each load when the terminal asks; the robot's own
force channel is read at the procedure's sample rate). What it prints is what the experiment
file then references: a `fit:` for the sensor block in simulation, the driver's two-point
`force_calibration` on hardware (the serial board's calibration is a line)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from coopgrasp.config.components import (
    CalibrationProcedureConfig,
    FlexiforceA201Config,
    SensorCalibrationConfig,
)
from coopgrasp.config.load import Loaded
from coopgrasp.core.errors import BuildError
from coopgrasp.core.setup import ComponentContext, component_rng
from coopgrasp.registry import Registries
from coopgrasp.sensors.calibration import Calibration, Step, calibrated, lab_seconds, run_procedure


class CalibrationFailed(Exception):
    """The bench's readings cannot give a calibration (a disconnected or dead channel)."""


def procedure_of(loaded: Loaded, robot: str) -> CalibrationProcedureConfig:
    """The robot's calibration procedure; BuildError located at the sensor when it has none."""
    exp = loaded.model
    if robot not in exp.robots:
        raise BuildError(("robots",), f"no robot {robot!r} (robots: {', '.join(exp.robots)})")
    sensor = exp.robots[robot].sensor
    if not isinstance(sensor, FlexiforceA201Config) or sensor.calibration is None:
        raise BuildError(
            ("robots", robot, "sensor"),
            "no calibration procedure: give the flexiforce_a201 sensor "
            "calibration: {procedure: {loads_n: [...]}}",
        )
    return sensor.calibration.procedure


def simulated(loaded: Loaded, registries: Registries, robot: str) -> Calibration:
    """The procedure on the robot's sensor model: the calibration a build of the experiment
    without a `fit:` uses (from the same cache)."""
    exp = loaded.model
    proc = procedure_of(loaded, robot)
    cfg = exp.robots[robot].sensor.model_copy(
        update={"calibration": SensorCalibrationConfig(procedure=proc)}
    )
    path = ("robots", robot, "sensor")
    ctx = ComponentContext(robot, path, exp.dt_s, component_rng(exp.seed, robot, "sensor"))
    sensor = registries.kind("sensor").create(cfg, ctx, at=path)
    return sensor.calibration


def fit_block(cal: Calibration) -> str:
    """The `fit:` of the sensor's calibration block, as YAML."""
    coeffs = ", ".join(repr(c) for c in cal.coefficients)
    return f"fit: {{coefficients: [{coeffs}], offset_n: {cal.offset_n!r}}}"


class TerminalBench:
    """A real force channel at the bench: `ask` tells the person what to do and waits for them;
    the robot's force is read through the hardware backend at the procedure's rate, with the
    motors commanded zero torque."""

    def __init__(
        self,
        backend: Any,
        index: int,
        proc: CalibrationProcedureConfig,
        ask: Callable[[str], None],
    ) -> None:
        self.backend, self.index, self.ask = backend, index, ask
        self.period_s = 1.0 / proc.sample_hz
        self.n_robots = len(backend.readings)

    def place(self, step: Step) -> None:
        """Ask for the step's load and wait until it is there."""
        self.ask(f"{step.what}, hold {step.hold_s:g} s: press Enter when it is in place")

    def record(self, n: int) -> np.ndarray:
        """n readings of the robot's force channel (N), one per sample period."""
        out = np.empty(n)
        next_t = time.perf_counter()
        for k in range(n):
            for i in range(self.n_robots):
                self.backend.command(i, np.zeros(self.backend.readings[i].q_rad.size))
            self.backend.step()
            reading = self.backend.read(self.index)
            if reading.fault:
                raise CalibrationFailed(f"the force channel failed: {reading.fault}")
            out[k] = reading.force_n
            next_t += self.period_s
            time.sleep(max(0.0, next_t - time.perf_counter()))
        return out


def on_hardware(
    loaded: Loaded, registries: Registries, robot: str, ask: Callable[[str], None]
) -> tuple[Calibration, str]:
    """The procedure at the bench; returns the fit of the load against the robot's present
    force reading and the driver's new `force_calibration` (a line: degree 1)."""
    from coopgrasp.pipeline.build import build

    proc = procedure_of(loaded, robot)
    if proc.degree != 1:
        raise BuildError(
            ("robots", robot, "sensor", "calibration", "procedure", "degree"),
            "the serial board's force calibration is a line: use degree: 1 on hardware",
        )
    names = list(loaded.model.robots)
    runtime = build(loaded, registries)
    try:
        backend = runtime.backend
        index = names.index(robot)
        ask(f"calibrating {robot}: about {lab_seconds(proc) / 60:.0f} min of loads")
        cal = run_procedure(proc, TerminalBench(backend, index, proc, ask))
    finally:
        runtime.backend.close()
    if not np.isfinite(cal.coefficients).all() or len(set(cal.readings_n)) < 2:
        seen = ", ".join(f"{r:.3g}" for r in cal.readings_n)
        raise CalibrationFailed(
            f"the readings did not follow the loads ({seen} N at each load): is the sensor "
            "connected and loaded?"
        )
    old = loaded.model.robots[robot].driver.force_calibration
    scale = (old.force_n[1] - old.force_n[0]) / (old.adc_counts[1] - old.adc_counts[0])
    forces = [
        calibrated(cal, old.force_n[0] + scale * (c - old.adc_counts[0])) for c in old.adc_counts
    ]
    counts = ", ".join(f"{c:g}" for c in old.adc_counts)
    block = (
        f"force_calibration: {{adc_counts: [{counts}], force_n: [{forces[0]!r}, {forces[1]!r}]}}"
    )
    return cal, block
