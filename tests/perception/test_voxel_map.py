"""Voxel map: ray carving, clamping, queries, dense crops, bad input."""

import numpy as np
import pytest

from fp_flight.perception import FREE, OCCUPIED, UNKNOWN, VoxelMap
from fp_flight.perception.voxel_map import LOG_ODDS_MAX_Q, LOG_ODDS_MIN_Q, LOG_ODDS_QUANTUM

V = 0.2


def centre(i, j, k):
    return (np.array([i, j, k], float) + 0.5) * V


def test_single_ray_carves_free_and_marks_hit():
    m = VoxelMap(V)
    o = centre(0, 0, 0)
    end = centre(10, 0, 0)
    st = m.integrate(o, end[None], max_range=10.0)
    assert st.hits == 1 and st.truncated == 0
    xs = np.array([centre(i, 0, 0) for i in range(12)])
    q = m.query(xs)
    assert list(q[:10]) == [FREE] * 10
    assert q[10] == OCCUPIED and q[11] == UNKNOWN
    assert m.query(centre(0, 1, 0)[None])[0] == UNKNOWN
    assert m.log_odds(end[None])[0] == pytest.approx(0.85, abs=1e-6)
    assert m.log_odds(xs[3:4])[0] == pytest.approx(-0.40, abs=1e-6)


def test_diagonal_ray_is_six_connected_and_negative_coordinates_work():
    m = VoxelMap(V)
    o = np.array([-1.05, -2.03, 0.51])
    end = np.array([1.33, 0.71, -1.42])
    m.integrate(o, end[None], max_range=10.0)
    known = np.floor(m.known_centers() / V).astype(int)
    assert len(known) > 10
    # consecutive voxels of one DDA walk differ by one step on one axis: a 6-connected set
    start = np.floor(o / V).astype(int)
    stop = np.floor(end / V).astype(int)
    assert np.abs(stop - start).sum() + 1 == len(known)
    assert m.query(end[None])[0] == OCCUPIED
    assert m.query(o[None])[0] == FREE


def test_beyond_max_range_carves_free_up_to_max_range_only():
    m = VoxelMap(V)
    o = centre(0, 0, 0)
    far = o + np.array([50.0, 0, 0])
    st = m.integrate(o, far[None], max_range=2.0)
    assert st.truncated == 1 and st.hits == 0
    assert m.query((o + [1.9, 0, 0])[None])[0] == FREE
    assert m.query((o + [2.0, 0, 0])[None])[0] == FREE  # the end voxel of a no-return ray
    assert m.query((o + [2.3, 0, 0])[None])[0] == UNKNOWN
    assert len(m.occupied_centers()) == 0


def test_clamping_of_hits_and_misses():
    m = VoxelMap(V)
    o = centre(0, 0, 0)
    end = centre(5, 0, 0)
    for _ in range(20):
        m.integrate(o, end[None], 10.0)
    assert m.log_odds(end[None])[0] == pytest.approx(LOG_ODDS_MAX_Q * LOG_ODDS_QUANTUM)
    assert m.log_odds(centre(2, 0, 0)[None])[0] == pytest.approx(LOG_ODDS_MIN_Q * LOG_ODDS_QUANTUM)
    # an occupied voxel later seen through: misses bring it back to free (clamping allows it)
    for _ in range(12):
        m.integrate(o, centre(9, 0, 0)[None], 10.0)
    assert m.query(end[None])[0] == FREE


def test_hit_wins_over_miss_within_one_scan():
    m = VoxelMap(V)
    o = centre(0, 0, 0)
    m.integrate(o, np.array([centre(3, 0, 0), centre(8, 0, 0)]), 10.0)
    assert m.query(centre(3, 0, 0)[None])[0] == OCCUPIED


def test_version_increments_only_on_change():
    m = VoxelMap(V)
    assert m.version == 0
    o = centre(0, 0, 0)
    m.integrate(o, centre(4, 0, 0)[None], 10.0)
    v1 = m.version
    assert v1 == 1
    m.integrate(o, np.zeros((0, 3)), 10.0)
    assert m.version == v1
    for _ in range(30):  # saturate: clamped values stop changing
        m.integrate(o, centre(4, 0, 0)[None], 10.0)
    v2 = m.version
    m.integrate(o, centre(4, 0, 0)[None], 10.0)
    assert m.version == v2


def test_bad_input_is_dropped_and_counted():
    m = VoxelMap(V)
    o = np.zeros(3)
    pts = np.array([[1.0, 0, 0], [np.nan, 0, 0], [np.inf, 1, 1], [0, 0, 0]])
    st = m.integrate(o, pts, 10.0)
    assert st.dropped == 3 and st.hits == 1
    st = m.integrate(np.array([np.nan, 0, 0]), pts, 10.0)
    assert st.dropped == 4 and st.hits == 0
    st = m.integrate(o, np.zeros((0, 3)), 10.0)
    assert st.n_rays == 0
    q = m.query(np.array([[np.nan, 0, 0], [1e30, 0, 0]]))
    assert list(q) == [UNKNOWN, UNKNOWN]


def test_dense_crop_matches_queries_and_centres_filter():
    rng = np.random.default_rng(1)
    m = VoxelMap(V)
    o = np.array([0.3, -0.2, 1.0])
    d = rng.normal(size=(3000, 3))
    pts = o + d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(0.5, 4.0, (3000, 1))
    m.integrate(o, pts, 3.0)
    lo, hi = np.array([-2.0, -1.5, 0.0]), np.array([1.7, 2.2, 2.5])
    origin, states = m.dense(lo, hi)
    grid = np.stack(np.meshgrid(*[np.arange(s) for s in states.shape], indexing="ij"), -1)
    centres = origin + (grid.reshape(-1, 3) + 0.5) * V
    assert np.all(centres >= lo - 1e-9) and np.all(centres <= hi + 1e-9)
    assert np.array_equal(states.reshape(-1), m.query(centres))
    assert (states == FREE).sum() > 100 and (states == OCCUPIED).sum() > 10
    known = m.known_centers(lo, hi)
    assert len(known) == int((states != UNKNOWN).sum())
    occ = m.occupied_centers(lo, hi)
    assert len(occ) == int((states == OCCUPIED).sum())
    assert np.all(m.query(occ) == OCCUPIED)


def test_map_is_sparse_far_from_origin():
    m = VoxelMap(V, initial_blocks=16)
    o = np.array([1000.0, -2000.0, 5.0])
    m.integrate(o, (o + [3.0, 0, 0])[None], 10.0)
    assert m.n_blocks <= 4
    assert m.nbytes() < 100_000
    assert m.query((o + [3.0, 0, 0])[None])[0] == OCCUPIED


def test_long_rays_in_all_directions_are_carved_in_parts():
    m = VoxelMap(V)
    o = np.array([0.1, 0.1, 0.1])
    ends = o + np.array([[60.0, 60, 60], [-60, -60, -60], [60, -60, 0], [-60, 60, 10]])
    st = m.integrate(o, ends, max_range=150.0)
    assert st.hits == 4 and st.dropped == 0
    assert np.all(m.query(ends) == OCCUPIED)
    assert np.all(m.query(o + (ends - o) * 0.5) == FREE)
    assert m.nbytes() < 50e6


def test_wrong_shapes_give_clear_errors():
    m = VoxelMap(V)
    with pytest.raises(ValueError, match="points_world"):
        m.integrate(np.zeros(3), np.zeros((6, 2)), 10.0)
    with pytest.raises(ValueError, match="origin_world"):
        m.integrate(np.zeros(2), np.zeros((6, 3)), 10.0)
    with pytest.raises(ValueError, match="points"):
        m.query(np.zeros((4, 2)))
    assert m.query(np.array([0.1, 0.1, 0.1])).shape == (1,)
    with pytest.raises(ValueError):
        VoxelMap(0.0)
