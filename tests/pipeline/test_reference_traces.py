"""The shipped experiments reproduce their kept traces tick by tick (tests/reference_traces.py).

Bit for bit where the packages the traces were made with are installed; another numpy,
Pinocchio or pybullet may round differently, so then the comparison is skipped with the reason.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests import reference_traces as ref


def _compare(name: str) -> None:
    if ref.versions() != ref.recorded_versions():
        pytest.skip(f"traces made with {ref.recorded_versions()}, installed {ref.versions()}")
    kept = ref.load(name)
    now = ref.trace(name)
    assert json.loads(str(now["events"])) == json.loads(str(kept["events"]))
    assert now.keys() == kept.keys()
    for key in kept:
        if key == "events":
            continue
        assert now[key].shape == kept[key].shape, key
        np.testing.assert_allclose(now[key], kept[key], rtol=0, atol=1e-12, err_msg=key)


@pytest.mark.slow
def test_ideal_grasp_reproduces_its_trace() -> None:
    _compare("ideal_grasp")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["stable_grasp", "transport"])
def test_pybullet_experiments_reproduce_their_traces(name: str) -> None:
    _compare(name)
