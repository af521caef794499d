"""`coopgrasp calibrate EXPERIMENT --robot NAME` (issue 24, item 1): in simulation it runs the
procedure on the sensor model and prints the fit a build uses; on hardware it asks for each load
at the terminal and reads the robot's own force channel."""

from __future__ import annotations

import re

import numpy as np
import pytest

from tests.conftest import error_lines

EXP = """name: cal
duration_s: 1
seed: 5
backend: {type: ideal}
object: {position_m: [0, 0, 0]}
robots:
  left:
    approach_axis: [1, 0, 0]
    sensor:
      type: flexiforce_a201
      full_scale_n: 15.0
      calibration: {procedure: {loads_n: [0.5, 1.0, 1.5, 2.0], hold_s: 10.0}FIT}
    controller: {type: optimal_admittance, gamma: 0.001}
    trajectory: {type: waypoints, points: [{t_s: 0, position_m: [-0.03, 0, 0]}]}
"""


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COOPGRASP_CACHE_DIR", str(tmp_path / "cache"))


def test_the_printed_fit_is_the_calibration_a_build_uses(write, cli, registries) -> None:
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build

    path = write("cal.yaml", EXP.replace("FIT", ""))
    done = cli("calibrate", path, "--robot", "left")
    assert done.returncode == 0, done.stderr
    fit = re.search(r"fit: \{.*\}", done.stdout)[0]
    simulated = build(load_experiment(path, registries), registries).channels[0].sensor
    pasted = write("pasted.yaml", EXP.replace("FIT", ", " + fit))
    inline = build(load_experiment(pasted, registries), registries).channels[0].sensor
    assert inline.calibration.coefficients == simulated.calibration.coefficients
    assert inline.calibration.offset_n == simulated.calibration.offset_n
    assert inline.range_n == simulated.range_n
    # the readings it prints are the loop's middles, above the loads (the element's bow)
    readings = [float(r) for r in re.search(r"read ([0-9., ]+) N", done.stdout)[1].split(", ")]
    assert np.all(np.array(readings) > [0.5, 1.0, 1.5, 2.0])


def test_a_robot_without_a_procedure_is_located(write, cli) -> None:
    text = EXP.replace(
        "      calibration: {procedure: {loads_n: [0.5, 1.0, 1.5, 2.0], hold_s: 10.0}FIT}\n", ""
    )
    path = write("none.yaml", text)
    done = cli("calibrate", path, "--robot", "left")
    assert done.returncode == 2
    (line,) = error_lines(done.stderr)
    assert line.startswith(f"{path}:10:") and "robots.left.sensor: no calibration procedure" in line
    done = cli("calibrate", path, "--robot", "right")
    assert done.returncode == 2 and "no robot 'right'" in done.stderr


SHORT = (
    "robots.parallel.sensor.calibration={procedure: {loads_n: [1.0, 2.0], hold_s: 0.2,"
    " read_s: 0.1, ramp_s: 0.1, conditioning_cycles: 1, conditioning_hold_s: 0.1, rest_s: 0.1,"
    " degree: 1}}"
)


@pytest.mark.slow
def test_on_hardware_it_asks_for_each_load_and_reads_the_channel(tmp_path) -> None:
    """Against the emulated boards (nothing presses on the fingertip, so the channel reads no
    load): every step is asked for at the terminal, the robot's force channel is read, and
    readings that do not follow the loads are a failed calibration (exit 1), not a fit."""
    import subprocess

    from tests.backends.hardware.conftest import CLI, HW, emulate, port_overrides

    with emulate(tmp_path, ["parallel", "serial"]) as emu:
        args = [*CLI, "calibrate", str(HW), "--robot", "parallel", "--set", SHORT]
        done = subprocess.run(
            [*args, *port_overrides(emu.ports)],
            input="\n" * 40,
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert done.returncode == 1, done.stdout + done.stderr
    asked = [ln for ln in done.stdout.split("press Enter") if ln.strip()]
    assert "conditioning 1/1: place 2.2 N" in done.stdout
    assert (
        "from below: place 1 N" in done.stdout and "from above: bring it down to 2 N" in done.stdout
    )
    assert len(asked) >= 9  # conditioning 2, rest, 2 x (press, off), 2 x (peak, down, off)
    assert "did not follow the loads" in done.stderr


def test_hardware_needs_a_line(write, cli) -> None:
    from tests.backends.hardware.conftest import HW

    proc = SHORT.replace("degree: 1", "degree: 2").replace(
        "loads_n: [1.0, 2.0]", "loads_n: [1.0, 2.0, 3.0]"
    )
    done = cli("calibrate", HW, "--robot", "parallel", "--set", proc)
    assert done.returncode == 2, done.stderr
    assert "calibration.procedure.degree" in done.stderr and "a line" in done.stderr
