"""The History: one row per tick, preallocated, shared with a writer process by a file map."""

from __future__ import annotations

import numpy as np
import pytest

from coopgrasp.core.history import History


def test_record_writes_the_row_and_counts_it() -> None:
    h = History(10, ["a", "b"], [2, 3], [2, 3])
    assert h.count == 0 and h.q[1].shape == (10, 3)
    forces, x = np.array([1.0, 2.0]), np.arange(6.0).reshape(2, 3)
    h.record(0, 1000, forces, x, x + 1, np.array([0.0, 0.25, 0.1]))
    assert h.count == 1 and h.t_ns[0] == 1000 and h.derived == 0
    assert h.force[0].tolist() == [1.0, 2.0] and h.x_c[0, 1].tolist() == [4.0, 5.0, 6.0]


def test_derive_gives_each_rows_gaps_and_separation_in_bulk() -> None:
    """gap_i = (object - X_i) . approach_i per row, H = gap_i + gap_j: the per-tick formula,
    over rows derived in several pieces, and nothing past `stop`."""
    rng = np.random.default_rng(3)
    h = History(50, ["a", "b", "c"], [1, 1, 1], [1, 1, 1])
    approach = rng.normal(size=(3, 3))
    approach /= np.linalg.norm(approach, axis=1, keepdims=True)
    h.x[:] = rng.normal(size=h.x.shape)
    h.object[:] = rng.normal(size=h.object.shape)
    for stop in (0, 7, 7, 31, 40):
        h.derive(stop, approach, (2, 0))
        assert h.derived == stop
    expected = np.array(
        [[(h.object[k] - h.x[k, i]) @ approach[i] for i in range(3)] for k in range(40)]
    )
    np.testing.assert_allclose(h.gap[:40], expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(h.separation[:40], expected[:, 2] + expected[:, 0], atol=1e-15)
    assert not h.gap[40:].any() and not h.separation[40:].any()
    h.derive(50, approach, None)
    assert np.isnan(h.separation[40:]).all() and h.derived == 50


def test_a_shared_history_is_seen_by_another_mapping_and_unlinks() -> None:
    h = History.shared(History(5, ["a"], [2], [2]).shape)
    assert h.shared_path is not None and h.shared_path.exists()
    other = History.attach(h.shape, h.shared_path)
    h.force[3, 0] = 7.5
    h.q[0][2] = [1.0, 2.0]
    assert other.force[3, 0] == 7.5 and other.q[0][2].tolist() == [1.0, 2.0]
    path = h.shared_path
    h.release()
    assert not path.exists() and h.shared_path is None
    h.force[4, 0] = 1.0  # the mappings stay valid after the name is gone
    assert other.force[4, 0] == 1.0


def test_a_ring_keeps_the_last_rows_and_says_which() -> None:
    h = History(10, ["a"], [1], [1], rows=4)
    assert h.ring and h.rows == 4 and h.capacity == h.n_ticks == 10 and h.force.shape == (4, 1)
    for k in range(7):
        h.record(
            k, k * 1_000_000, np.array([float(k)]), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(3)
        )
    assert h.count == 7 and h.first == 3 and h.slot(6) == 2
    assert h.segments(3, 7) == [(3, slice(3, 4)), (4, slice(0, 3))]
    assert h.take(h.force, 3, 7)[:, 0].tolist() == [3.0, 4.0, 5.0, 6.0]
    assert h.t_s.tolist() == [k * 1_000_000 * 1e-9 for k in range(3, 7)]
    with pytest.raises(ValueError):
        h.segments(2, 7)  # more ticks than the ring holds


def test_a_ring_is_shared_with_another_mapping() -> None:
    """The live view maps the ring and reads how far the loop has derived."""
    h = History.shared(History(8, ["a"], [1], [1], rows=4).shape)
    other = History.attach(h.shape, h.shared_path)
    assert other.ring and other.rows == 4
    for k in range(6):
        h.record(k, k * 1000, np.ones(1), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(3))
    h.derive(h.count, np.array([[1.0, 0.0, 0.0]]), None)
    assert other.derived == 6 and other.t_ns[h.slot(5)] == 5000
    h.release()


def test_a_whole_history_is_not_a_ring() -> None:
    h = History(5, ["a"], rows=5)
    assert not h.ring and h.rows == 5 and h.slot(4) == 4
