"""Claims whose bounds follow from the closed-form tau over the declared uncertainty
(`uncertain:`, control/bounds.py), claims that cannot be judged (F_r = 0, an empty window:
never a pass), and a safe-stopped run judged once (the table's settling is the claim's)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopgrasp.analysis.claims import check_claims
from coopgrasp.analysis.digest import Digest
from coopgrasp.analysis.metrics import compute_metrics
from coopgrasp.config.claims import ExpectConfig
from coopgrasp.control.admittance import grasp_time_constants_s, time_constant_s
from coopgrasp.control.bounds import (
    TimeConstant,
    experiment_time_constant,
    slowest_time_constant_s,
)
from coopgrasp.core.history import History
from coopgrasp.core.records import EventRecord
from tests.conftest import ROOT

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")


def _history(fr: float = 1.0, n: int = 4000, tau: float = 0.5, dt: float = 1e-3) -> History:
    """Two fingers touching at 0.2 s, their error decaying with `tau` from F_r (N)."""
    h = History(n, ["a", "b"])
    for k in range(n):
        t = k * dt
        f = np.zeros(2) if t < 0.2 else np.full(2, fr * (1 - np.exp(-(t - 0.2) / tau)))
        h.force_true[k] = f
        h.force_ref[k] = fr
        h.record(k, int(round(t * 1e9)), f, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(3))
    return h


TAU = TimeConstant(0.5, 800.0, "tau = 0.5 s (a test's)")


def test_settling_in_time_constants_counts_from_the_last_first_contact() -> None:
    # into 5 % at 0.2 + 0.5 ln 20 = 1.698 s; contact at 0.2 s (10 % of F_r at 0.253 s)
    h = _history()
    contact = 0.2 + 0.5 * np.log(1 / 0.9)
    for n_tau, ok in ((3.5, True), (2.5, False)):
        expect = ExpectConfig.model_validate({"settling": {"within_time_constants": n_tau}})
        (c,) = check_claims(expect, h, [], None, tau=TAU)
        assert c.passed is ok, c.figure
        bound = contact + n_tau * 0.5
        assert f"{contact:.2f} s (the last first contact) + {n_tau:g} tau" in c.figure
        assert f"= {bound:.2f} s;" in c.figure
        assert "tau = 0.5 s (a test's)" in c.figure


def test_a_run_shorter_than_the_bound_is_not_judged_and_names_it() -> None:
    h = _history()
    expect = ExpectConfig.model_validate({"settling": {"within_time_constants": 10}})
    (c,) = check_claims(expect, h, [], None, tau=TAU)  # bound 5.25 s, the run 4 s
    assert c.passed is None and "not judged: the run ends at 4.00 s, before its bound" in c.figure


def test_exactly_one_bound_is_given() -> None:
    with pytest.raises(ValueError, match="exactly one of within_s and within_time_constants"):
        ExpectConfig.model_validate({"settling": {"within_s": 3, "within_time_constants": 2}})
    with pytest.raises(ValueError, match="exactly one"):
        ExpectConfig.model_validate({"recovery": {}})


def test_recovery_in_time_constants() -> None:
    h = _history()
    h.force[2000:2100] = 0.5  # a push at 2 s: back in the band at 2.1 s
    events = [EventRecord(2.0, "push_object.start", 1, {})]
    for n_tau, ok in ((0.3, True), (0.1, False)):
        expect = ExpectConfig.model_validate({"recovery": {"within_time_constants": n_tau}})
        (c,) = check_claims(expect, h, events, None, tau=TAU)
        assert c.passed is ok and f"{n_tau:g} tau = {n_tau * 0.5:.2f} s" in c.figure


@settings(max_examples=40, deadline=None)
@given(
    gains=st.lists(st.floats(1e-4, 5e-3), min_size=2, max_size=2),
    alpha=st.floats(0.0, 0.5),
    k_o=st.floats(100, 5000),
)
def test_the_slowest_tau_is_the_closed_form(gains, alpha, k_o) -> None:
    pinch = [(1, 0, 0), (-1, 0, 0)]
    free = slowest_time_constant_s(gains, [alpha, alpha], k_o, pinch, True)
    assert free == pytest.approx(max(grasp_time_constants_s(gains, alpha, k_o, pinch)))
    assert free == pytest.approx(time_constant_s(float(np.mean(gains)), alpha, k_o))
    fixed = slowest_time_constant_s(gains, [alpha, alpha], k_o, pinch, False)
    assert fixed == pytest.approx(max(time_constant_s(g, alpha, k_o) for g in gains))


def test_the_experiments_tau_is_at_the_softest_declared_stiffness(registries) -> None:
    from coopgrasp.config.load import load_experiment

    loaded = load_experiment(IDEAL, registries, ["uncertain.stiffness_n_per_m=[400, 1600]"])
    tc = experiment_time_constant(loaded.model.model_dump(mode="json"))
    mean = (0.00022 + 0.001) / 2
    assert tc is not None and tc.stiffness_n_per_m == 400
    assert tc.tau_s == pytest.approx((1 + 0.1 * mean * 400) / (mean * 400))
    assert "K_o = 400 N/m, the softest of [400, 1600] N/m" in tc.formula
    # a run outside the declared range widens it to itself, and says so
    loaded = load_experiment(
        IDEAL,
        registries,
        ["uncertain.stiffness_n_per_m=[400, 1600]", "object.stiffness_n_per_m=300"],
    )
    tc = experiment_time_constant(loaded.model.model_dump(mode="json"))
    assert tc is not None and tc.stiffness_n_per_m == 300
    assert "outside the declared [400, 1600] N/m" in tc.formula


def test_a_bad_range_is_a_located_error(cli) -> None:
    out = cli("validate", IDEAL, "--set", "uncertain.stiffness_n_per_m=[1600, 400]")
    assert out.returncode == 2 and "uncertain.stiffness_n_per_m" in out.stderr


# --- claims that cannot be judged ------------------------------------------------------------


def _at_zero_reference() -> History:
    h = _history()
    h.force_ref[: h.count] = 0.0
    h.force[: h.count] = 0.0
    h.force_true[: h.count] = 0.0
    return h


@pytest.mark.parametrize(
    "claim",
    [
        {"true_force": {"windows_s": [[1.0, 2.0]]}},
        {"force_error_rms": [{"window_s": [1.0, 2.0], "max_n": 0.01}]},
        {"settling": {"within_s": 1.0}},
        {"recovery": {"within_s": 1.0}},
    ],
    ids=lambda c: next(iter(c)),
)
def test_at_zero_reference_force_a_claim_cannot_be_judged_and_never_passes(claim) -> None:
    # an untouched object has no force error: these passed vacuously before
    expect = ExpectConfig.model_validate(claim)
    events = [EventRecord(1.5, "push_object.start", 1, {})]
    (c,) = check_claims(expect, _at_zero_reference(), events, None)
    assert c.passed is False and "cannot be judged: F_r = 0 N for a, b" in c.figure


@pytest.mark.parametrize(
    "claim",
    [
        {"true_force": {"windows_s": [[1.0001, 1.0002]]}},
        {"force_error_rms": [{"window_s": [1.0001, 1.0002], "max_n": 0.01}]},
    ],
    ids=lambda c: next(iter(c)),
)
def test_an_empty_window_cannot_be_judged_and_never_passes(claim) -> None:
    (c,) = check_claims(ExpectConfig.model_validate(claim), _history(), [], None)
    assert c.passed is False and "holds no tick" in c.figure


def test_overshoot_at_zero_reference_is_not_a_percentage() -> None:
    m = compute_metrics(_at_zero_reference(), [], None)
    assert all(f.overshoot_percent is None for f in m.forces)


# --- one number from one place ------------------------------------------------------------


def test_a_safe_stop_ends_the_judged_run_for_the_claims_as_for_the_table() -> None:
    h = _history()
    h.force[3000:] = 0.0  # released after the safe stop at 3 s
    events = [EventRecord(3.0, "safety.safe_stop", 2, {"message": "x"})]
    expect = ExpectConfig.model_validate({"settling": {"within_s": 2.0}})
    metrics = compute_metrics(h, events, None)
    (c,) = check_claims(expect, h, events, None)
    table = metrics.forces[0].settling_time_s
    assert c.passed and table is not None and c.value == pytest.approx(table)
    assert f"{table:.2f} s" in c.figure
    # the digest of a ring History says the same
    d = Digest(["a", "b"], None, expect)
    d.rows(h, h.count, events)
    (cd,) = d.claims()
    assert cd.value == pytest.approx(c.value) and cd.passed == c.passed


# --- tilt of the grasp axis, apart from the spin about it ----------------------------------


def _quat(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.array([*(a * np.sin(angle / 2)), np.cos(angle / 2)])


def _mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    pv, pw, qv, qw = p[:3], p[3], q[:3], q[3]
    return np.array([*(pw * qv + qw * pv + np.cross(pv, qv)), pw * qw - pv @ qv])


@settings(max_examples=80, deadline=None)
@given(
    tilt=st.floats(0.0, 3.0),
    spin=st.floats(0.0, 3.0),
    start=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.1, 1)),
    start_angle=st.floats(0, 3),
)
def test_tilt_and_spin_are_the_swing_and_the_twist(tilt, spin, start, start_angle) -> None:
    from coopgrasp.analysis.metrics import tilt_deg, tilt_spin_deg

    u = np.array([0.0, 0.0, 1.0])  # the grasp axis (world)
    q0 = _quat(start, start_angle)  # any starting orientation
    # a twist about u by `spin`, then a swing about a perpendicular axis by `tilt` (world)
    rel = _mul(_quat([1.0, 0.3, 0.0], tilt), _quat(u, spin))
    quats = np.array([q0, _mul(rel, q0)])
    t, s = tilt_spin_deg(quats, u)
    assert t[0] == pytest.approx(0, abs=1e-5) and s[0] == pytest.approx(0, abs=1e-5)
    assert t[1] == pytest.approx(np.degrees(tilt), abs=1e-5)
    assert s[1] == pytest.approx(np.degrees(spin), abs=1e-5)
    if tilt == 0:  # a pure spin: the whole rotation, none of it tilt
        assert tilt_deg(quats)[1] == pytest.approx(np.degrees(spin), abs=1e-4)


def test_the_grasp_axis_of_a_pinch_and_of_three_fingers_round_a_cylinder() -> None:
    from coopgrasp.analysis.metrics import grasp_axis

    pinch = grasp_axis([(1, 0, 0), (-1, 0, 0)])
    assert pinch is not None and abs(pinch @ (1, 0, 0)) == pytest.approx(1)
    three = grasp_axis([(1, 0, 0), (-0.5, 0.866, 0), (-0.5, -0.866, 0)])
    assert three is not None and abs(three @ (0, 0, 1)) == pytest.approx(1)
    assert grasp_axis([(1, 0, 0), (0, 1, 0), (0, 0, 1)]) is None
