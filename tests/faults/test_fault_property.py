"""A property over fault sequences on the ideal backend with the truth check off: the
supervisor alone, on measured data, stops every negative, NaN, spike, saturation and
stuck-after-contact fault; no run ends well with the true force above max_force_n or a
non-finite offset; a fault declared for tick k acts on tick k."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT

IDEAL = ROOT / "experiments" / "ideal_grasp.yaml"
ROBOTS = ("parallel", "serial")
DURATION_S = 9.0
FLEXI = "{type: flexiforce_a201, full_scale_n: 10.0}"

fault = st.fixed_dictionaries(
    {
        "kind": st.sampled_from(["negative", "nan", "spike", "saturation", "stuck"]),
        "robot": st.sampled_from(ROBOTS),
        # after first contact (about 1.2 s): before it, a stuck sensor reads the zero of no
        # contact and cannot be told from it
        "tick": st.integers(1300, 7000),
        "duration_ticks": st.one_of(st.integers(1, 5), st.integers(6, 3000), st.just(10**6)),
        "magnitude": st.floats(0.0, 1.0),  # where in its kind's range
    }
)


def _event(f: dict, dt_s: float) -> str:
    kind, m = f["kind"], f["magnitude"]
    magnitude = {
        "negative": -(4.5 + 45.5 * m),  # below any true force of the run, by >= 0.5 N
        "spike": 10.5 + 90 * m,  # above max_force_n from any true force
        # 0: the sensor's own full scale (an ideal sensor's is infinite: not finite)
        "saturation": 0.0,
    }.get(kind, 0.0)
    fault_kind = "spike" if kind == "negative" else kind
    duration = f["duration_ticks"] * dt_s
    return (
        f"{{type: sensor_fault, robot: {f['robot']}, fault: {fault_kind}, "
        f"t_s: {f['tick'] * dt_s!r}, duration_s: {duration!r}, magnitude_n: {magnitude!r}}}"
    )


@pytest.mark.slow
@settings(
    max_examples=30,
    deadline=None,
    # a run is a second: shrinking a failure would take minutes (the report shows the case)
    phases=[Phase.explicit, Phase.reuse, Phase.generate],
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(
    faults=st.lists(fault, min_size=1, max_size=3),
    sensors=st.tuples(
        st.sampled_from(["{type: ideal}", FLEXI]), st.sampled_from(["{type: ideal}", FLEXI])
    ),
)
def test_the_supervisor_alone_stops_every_fault(faults, sensors) -> None:
    registries = default_registries(plugins=False)
    dt = 0.001
    overrides = [
        f"duration_s={DURATION_S}",
        "truth.enabled=false",
        f"robots.parallel.sensor={sensors[0]}",
        f"robots.serial.sensor={sensors[1]}",
        "events=[" + ", ".join(_event(f, dt) for f in faults) + "]",
    ]
    runtime = build(load_experiment(IDEAL, registries, overrides), registries)
    result = run(runtime)
    sup, h, lim = runtime.supervisor, runtime.history, runtime.experiment.safety
    n = h.count
    assert not [e for e in result.events if e.name.startswith("truth.")]  # the check is off

    # never a good end with the true force above the limit or a non-finite offset
    assert np.all(np.isfinite(h.x_r[:n])) and np.all(np.isfinite(h.x_c[:n]))
    if result.status == "completed":
        assert np.max(h.force_true[:n]) <= lim.max_force_n
    stop_tick = math.inf if sup.stopped_at is None else int(round(sup.stopped_at / dt))

    ordered = sorted(faults, key=lambda f: f["tick"])
    for j, f in enumerate(ordered):
        i, k0 = ROBOTS.index(f["robot"]), f["tick"]
        if k0 >= stop_tick or k0 >= n:
            continue  # the run had stopped: the fault came too late to matter
        # the fault line holds one fault per robot: a later one on the same robot replaces it
        later = [g["tick"] for g in ordered[j + 1 :] if g["robot"] == f["robot"]]
        k1 = min([k0 + f["duration_ticks"], n, *later])
        if k1 <= k0:
            continue  # replaced on its own tick by a fault declared after it: it never acts
        kind = f["kind"]
        if kind != "stuck":  # out of bounds on its first tick: stopped on that very tick
            assert stop_tick == k0, (f, sup.stop_reason)
            reading = h.force[k0, i]
            if kind == "nan":
                assert math.isnan(reading)
            elif kind == "saturation":
                assert reading == runtime.channels[i].sensor.range_n
            continue
        # stuck: the tick it starts repeats the last fresh reading
        assert h.force[k0, i] == h.force[k0 - 1, i]
        value = h.force[k0 - 1, i]
        if value <= lim.negative_force_n:
            continue  # a stuck zero reads as no contact
        # detectable: unchanged for stuck_time_s while X_r moved more than stuck_offset_m
        # (from X_r after the last fresh tick: the supervisor's reference is that or, in the
        # Python path, the tick before, which only makes it catch the fault earlier)
        moved = np.abs(h.x_r[k0 - 1 : k1 - 1, i] - h.x_r[k0 - 1, i])
        ticks = np.arange(k0, k1)
        long_enough = (ticks - (k0 - 1)) * dt >= lim.stuck_time_s + 1e-9
        caught = np.flatnonzero(long_enough & (moved > lim.stuck_offset_m * (1 + 1e-6)))
        if caught.size:
            assert stop_tick <= ticks[caught[0]], (f, sup.stop_reason)
