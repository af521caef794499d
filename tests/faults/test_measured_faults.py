"""Faults the supervisor must catch on measured data alone (negative readings, a stuck sensor,
one-tick faults, non-finite controller parameters), and the simulation's own verdicts on the
true force (`truth.force_limit`, `grasp.lost`), each tested on its own."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build, native_dispatch
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT

IDEAL = ROOT / "experiments" / "ideal_grasp.yaml"
FIXED = "backend.object_fixed=true"


def _run(registries, overrides, log=None):
    runtime = build(load_experiment(IDEAL, registries, overrides), registries)
    return runtime, run(runtime, log_path=log)


def _stop_code(result) -> str | None:
    stops = [e for e in result.events if e.name == "safety.safe_stop"]
    return stops[0].values["code"] if stops else None


def _fault(robot: str, fault: str, t_s: float, **extra) -> str:
    more = "".join(f", {k}: {v}" for k, v in extra.items())
    return f"events=[{{type: sensor_fault, robot: {robot}, fault: {fault}, t_s: {t_s}{more}}}]"


@pytest.mark.parametrize("robot", ["parallel", "serial"])
@pytest.mark.parametrize(("t_s", "magnitude"), [(4.0, -50.0), (12.0, -3.0), (12.0, -10.0)])
def test_a_negative_reading_safe_stops_before_it_drives_the_true_force_up(
    registries, robot, t_s, magnitude
) -> None:
    """The issue's reproducer (-50 N spike, object fixed) and its class: any reading below
    zero by more than the noise bound stops at once, so the true force never passes the limit
    (before the fix, -50 N drove it to 20 N and the run exited 0)."""
    runtime, result = _run(
        registries,
        [f"duration_s={t_s + 3}", FIXED, _fault(robot, "spike", t_s, magnitude_n=magnitude)],
    )
    assert result.status == "safe_stop" and _stop_code(result) == "force.negative"
    assert runtime.supervisor.stopped_at == pytest.approx(t_s, abs=1e-9)
    h = runtime.history
    assert np.max(h.force_true[: h.count]) < runtime.experiment.safety.max_force_n
    assert result.truth_failures == []


def test_noise_below_zero_within_the_bound_is_no_fault(registries) -> None:
    _, result = _run(
        registries, ["duration_s=6", FIXED, _fault("serial", "spike", 4, magnitude_n=-0.03)]
    )
    # 1 N of contact minus 0.03 N stays positive; at zero contact -0.03 N is within the bound
    assert result.status == "completed"


@pytest.mark.parametrize("sensor", ["{type: ideal}", "{type: flexiforce_a201, full_scale_n: 10.0}"])
@pytest.mark.parametrize("t_s", [1.5, 3.0])
def test_a_sensor_stuck_after_contact_safe_stops(registries, sensor, t_s) -> None:
    """Stuck during the transient: the reading stays, the controller keeps moving X_r."""
    runtime, result = _run(
        registries,
        ["duration_s=10", f"robots.parallel.sensor={sensor}", _fault("parallel", "stuck", t_s)],
    )
    assert result.status == "safe_stop" and _stop_code(result) == "sensor.stuck"
    lim = runtime.experiment.safety
    assert runtime.supervisor.stopped_at >= t_s + lim.stuck_time_s - 1e-9
    stop = [e for e in result.events if e.name == "safety.safe_stop"][0]
    assert "stayed" in stop.values["message"] and "check the sensor" in stop.values["message"]


def test_a_sensor_stuck_at_zero_from_the_start_says_it_cannot_be_told_from_no_contact(
    cli, tmp_path
) -> None:
    proc = cli(
        "run",
        IDEAL,
        "-q",
        "--no-log",
        "--duration",
        "4",
        "--set",
        "events=[{type: sensor_fault, robot: serial, fault: stuck, t_s: 0}]",
    )
    assert proc.returncode == 1, proc.stderr
    line = [x for x in proc.stderr.splitlines() if "never touched" in x][0]
    assert line.startswith("error: serial never touched the object")
    assert "stuck at zero from the start" in line and "cannot be told" in line
    assert "serial's true contact force reached" in line  # simulation knows better
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("fault", ["nan", "spike", "saturation"])
def test_a_one_tick_fault_acts_on_its_own_tick(registries, fault) -> None:
    """A fault lasting one tick (duration 1 ms) is not dropped: it acts on the tick declared."""
    runtime, result = _run(
        registries,
        [
            "duration_s=14",
            "robots.serial.sensor={type: flexiforce_a201, full_scale_n: 10.0}",
            _fault(
                "serial", fault, 12, duration_s=0.001, magnitude_n=20.0 if fault == "spike" else 0.0
            ),
        ],
    )
    assert result.status == "safe_stop"
    assert runtime.supervisor.stopped_at == pytest.approx(12.0, abs=1e-9)
    k = int(round(12.0 * runtime.experiment.rate_hz))
    f = runtime.history.force[k, 1]
    assert not math.isfinite(f) or f > runtime.experiment.safety.max_force_n or f >= 9.5


def test_a_dropout_starts_on_its_tick(registries) -> None:
    runtime, result = _run(
        registries, ["duration_s=13", _fault("parallel", "dropout", 12, duration_s=0.01)]
    )
    holds = [e for e in result.events if e.values.get("code") == "sensor.stale"]
    assert holds[0].t_s == pytest.approx(12.0, abs=1e-9)
    assert runtime.supervisor.counts["HOLD:sensor.stale"] == 10


@pytest.mark.parametrize(
    ("field", "value"),
    [("gain_m_per_n_s", math.inf), ("force_ref_n", math.inf), ("alpha_s", math.inf)],
)
@pytest.mark.parametrize("native", [True, False])
def test_non_finite_controller_parameters_are_an_offset_not_finite_stop(
    registries, field, value, native
) -> None:
    """gamma = inf or F_r = inf (built here, since the config refuses non-finite numbers):
    never a clamped full push, a safe stop on the first tick with the finite last offset."""
    # a native channel copies the controller's parameters when it is made: changed after the
    # build, the law reaches the compiled path by dispatching again (both paths are tested)
    runtime = build(load_experiment(IDEAL, registries, ["duration_s=3"]), registries, native=False)
    ctrl = runtime.channels[0].controller
    ctrl.params = ctrl.params._replace(**{field: value})
    native_dispatch(runtime, native)  # the compiled path, where chosen, copies the new law
    result = run(runtime)
    assert result.status == "safe_stop" and _stop_code(result) == "offset.not_finite"
    assert runtime.supervisor.stopped_at == 0.0
    h = runtime.history
    assert np.all(np.isfinite(h.x_r[: h.count])) and np.all(np.isfinite(h.x_c[: h.count]))
    assert np.max(np.abs(h.x_r[: h.count])) < runtime.experiment.safety.max_offset_m


def test_true_force_above_the_limit_is_its_own_verdict(registries, cli) -> None:
    """With the negative-reading check disabled (a bound of 100 N), the -50 N spike gets past
    the supervisor and squeezes the object: the truth check fails the run on its own."""
    over = [
        "duration_s=8",
        FIXED,
        "safety.negative_force_n=100",
        _fault("parallel", "spike", 4, magnitude_n=-50),
    ]
    runtime, result = _run(registries, over)
    assert result.status == "completed"  # the supervisor saw nothing wrong
    truth = [e for e in result.events if e.name == "truth.force_limit"]
    assert len(truth) == 1 and truth[0].values["robot"] == "parallel" and truth[0].level == 2
    assert float(truth[0].values["value"]) > 10.0 and result.truth_failures
    proc = cli("run", IDEAL, "-q", "--no-log", *[a for o in over for a in ("--set", o)])
    assert proc.returncode == 1, proc.stderr
    assert "error: truth.force_limit at t = " in proc.stderr and "Traceback" not in proc.stderr
    # the check is a switch: off, the same run passes (the supervisor alone is judged)
    runtime, result = _run(registries, [*over, "truth.enabled=false"])
    assert result.status == "completed" and not result.truth_failures
    assert not [e for e in result.events if e.name.startswith("truth.")]


def test_a_grasp_lost_after_contact_is_an_event(registries) -> None:
    runtime, result = _run(
        registries,
        ["duration_s=14", "events=[{type: contact_loss, t_s: 12, offset_m: [0, 0, 0.2]}]"],
    )
    lost = [e for e in result.events if e.name == "grasp.lost"]
    assert {e.values["robot"] for e in lost} == {"parallel", "serial"}
    cfg = runtime.experiment.truth
    for e in lost:
        assert e.t_s == pytest.approx(12.0 + cfg.grasp_lost_s, abs=0.002)
        assert float(e.values["since_s"]) == pytest.approx(12.0, abs=0.002)


def test_a_safe_stop_release_is_no_lost_grasp(registries) -> None:
    _, result = _run(registries, ["duration_s=14", _fault("serial", "nan", 12)])
    assert result.status == "safe_stop"
    assert not [e for e in result.events if e.name == "grasp.lost"]
