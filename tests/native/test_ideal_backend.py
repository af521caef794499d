"""The ideal backend's native step equals its Python step (`python_step`), over long random
command sequences with pushes, stiffness changes, a lag, a fixed object and a contact loss."""

from __future__ import annotations

import numpy as np
import pytest

from coopgrasp import native
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from tests.conftest import ROOT

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())


def _backend(registries, use_native: bool, experiment: str, overrides: list[str]):
    loaded = load_experiment(ROOT / "experiments" / experiment, registries, overrides)
    return build(loaded, registries, native=use_native).backend


@pytest.mark.parametrize(
    ("experiment", "overrides"),
    [
        ("ideal_grasp.yaml", []),
        ("ideal_grasp.yaml", ["backend.lag_s=0.01", "object.damping_n_s_per_m=2.0"]),
        ("ideal_grasp.yaml", ["backend.object_fixed=true"]),
        ("three_fingers_ideal.yaml", []),  # the object moves in the fingers' plane
    ],
    ids=["plain", "lag_damping", "fixed", "three_fingers"],
)
def test_native_step_equals_python_step(registries, experiment, overrides) -> None:
    py, nat = (_backend(registries, flag, experiment, overrides) for flag in (False, True))
    assert py._native is None and nat._native is not None
    n = len(py.readings)
    rng = np.random.default_rng(4)
    cmd = [nat.read(i).ee_position_m.copy() for i in range(n)]
    worst = peak = 0.0
    for k in range(20_000):
        for i in range(n):  # fingers wander into and out of contact
            push_in = 0.01 * py.approach[i] * (k % 4000 == 0)
            cmd[i] = cmd[i] + rng.normal(0, 2e-5, 3) + push_in
            py.command(i, cmd[i])
            nat.command(i, cmd[i])
        if k == 3000:
            for b in (py, nat):
                b.add_object_force(np.array([-0.6, 0.1, 0.0]))
        if k == 3400:
            for b in (py, nat):
                b.add_object_force(np.array([0.6, -0.1, 0.0]))
        if k == 9000:
            for b in (py, nat):
                b.set_object_stiffness(1500.0)
        if k == 15_000:
            for b in (py, nat):
                b.displace_object(np.array([0.0, 0.0, 0.2]))  # out of the grasp
        py.step()
        nat.step()
        for i in range(n):
            a, b = py.read(i), nat.read(i)
            peak = max(peak, a.force_true_n)
            worst = max(
                worst,
                abs(a.force_true_n - b.force_true_n),
                np.abs(a.ee_position_m - b.ee_position_m).max(),
            )
        worst = max(worst, np.abs(py.object_position() - nat.object_position()).max())
    assert worst <= 1e-9
    assert peak > 1.0  # the fingers did press into the object
    assert nat.present is False and py.present is False
