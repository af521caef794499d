"""The shipped experiments reproduce their kept traces tick by tick (tests/reference_traces.py).

Bit for bit (1e-12) where the packages the traces were made with are installed (constraints.txt
pins them; .ci/run installs them). With other versions of numpy, Pinocchio, pybullet or eigenpy
the comparison still runs, never skipped, within DIFFERENT_VERSIONS_ATOL (another version may
round differently, and a contact simulation carries a rounding difference along), and a
failure names the packages that differ.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests import reference_traces as ref

#: bit for bit, with the versions the traces were made with
SAME_VERSIONS_ATOL = 1e-12
#: with other versions: rounding-level differences (N, m, rad, N m), events identical
DIFFERENT_VERSIONS_ATOL = 1e-6


def version_note(recorded: dict[str, str], installed: dict[str, str]) -> str:
    """'' for the same versions, else 'pybullet 3.2.7 -> 3.2.8, numpy ...' (recorded -> now)."""
    differ = [
        f"{p} {recorded.get(p, '?')} -> {installed.get(p, '?')}"
        for p in sorted(set(recorded) | set(installed))
        if recorded.get(p) != installed.get(p)
    ]
    return ", ".join(differ)


def compare(kept: dict, now: dict, note: str) -> None:
    """Assert two traces agree: to SAME_VERSIONS_ATOL without a version note, else to
    DIFFERENT_VERSIONS_ATOL with the note (the packages that differ) in every failure."""
    atol = DIFFERENT_VERSIONS_ATOL if note else SAME_VERSIONS_ATOL
    why = f" (traces made with other versions: {note}; compared to {atol:g})" if note else ""
    assert json.loads(str(now["events"])) == json.loads(str(kept["events"])), "events" + why
    assert now.keys() == kept.keys(), why
    for key in kept:
        if key == "events":
            continue
        assert now[key].shape == kept[key].shape, key + why
        np.testing.assert_allclose(now[key], kept[key], rtol=0, atol=atol, err_msg=key + why)


def _compare(name: str) -> None:
    compare(ref.load(name), ref.trace(name), version_note(ref.recorded_versions(), ref.versions()))


def test_a_difference_names_the_packages_that_differ() -> None:
    kept = {"events": "[]", "force": np.zeros(3)}
    now = {"events": "[]", "force": np.array([0.0, 5e-7, 0.0])}
    recorded = {"numpy": "2.4.6", "pybullet": "3.2.7"}
    assert version_note(recorded, recorded) == ""
    note = version_note(recorded, {"numpy": "2.4.6", "pybullet": "3.2.8"})
    assert note == "pybullet 3.2.7 -> 3.2.8"
    compare(kept, now, note)  # within the stated tolerance: passes, not skipped
    with pytest.raises(AssertionError, match="5e-07|5.e-07"):
        compare(kept, now, "")  # the same versions: bit for bit
    now["force"][1] = 1e-3
    with pytest.raises(AssertionError, match=r"pybullet 3\.2\.7 -> 3\.2\.8"):
        compare(kept, now, note)


@pytest.mark.slow
def test_ideal_grasp_reproduces_its_trace() -> None:
    _compare("ideal_grasp")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["stable_grasp", "transport"])
def test_pybullet_experiments_reproduce_their_traces(name: str) -> None:
    _compare(name)
