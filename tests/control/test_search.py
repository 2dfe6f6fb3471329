"""CostField: one 26-connected Dijkstra on the voxel grid, checked against scipy's csgraph."""

import itertools

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from fp_flight.control.search import FREE, OCCUPIED, UNKNOWN, CostField, _pool, traversable_mask

ORIGIN = np.array([-1.0, 2.0, 0.5])


def reference_distances(ok: np.ndarray, start: tuple, cell: float) -> np.ndarray:
    """Dijkstra over an explicit 26-neighbour graph of the traversable cells."""
    shape = ok.shape
    ids = np.arange(ok.size).reshape(shape)
    rows, cols, w = [], [], []
    for off in itertools.product((-1, 0, 1), repeat=3):
        if off == (0, 0, 0):
            continue
        src = tuple(slice(max(0, -o), s - max(0, o)) for o, s in zip(off, shape, strict=True))
        dst = tuple(slice(max(0, o), s - max(0, -o)) for o, s in zip(off, shape, strict=True))
        both = ok[src] & ok[dst]
        rows.append(ids[src][both])
        cols.append(ids[dst][both])
        w.append(np.full(both.sum(), cell * np.linalg.norm(off)))
    g = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(ok.size, ok.size)).tocsr()
    return dijkstra(g, indices=int(ids[start])).reshape(shape)


def random_states(rng, shape, p_occ=0.15, p_unk=0.1):
    s = np.full(shape, FREE, dtype=np.int8)
    r = rng.random(shape)
    s[r < p_occ + p_unk] = UNKNOWN
    s[r < p_occ] = OCCUPIED
    return s


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_distances_match_scipy_dijkstra(seed):
    rng = np.random.default_rng(seed)
    states = random_states(rng, (14, 11, 4))
    states[1, 1, 1] = FREE
    voxel = 0.2
    start = ORIGIN + (np.array([1, 1, 1]) + 0.5) * voxel
    cf = CostField.compute(ORIGIN, states, voxel, start, clearance=0.0)
    ref = reference_distances(states == FREE, (1, 1, 1), voxel)
    np.testing.assert_allclose(cf.costs, ref, rtol=1e-9)
    # distance() on arbitrary points inside the cells, and outside the grid
    idx = np.argwhere(np.ones(states.shape, bool))
    pts = ORIGIN + (idx + rng.uniform(0.01, 0.99, idx.shape)) * voxel
    np.testing.assert_allclose(cf.distance(pts), ref[tuple(idx.T)], rtol=1e-9)
    assert np.all(np.isinf(cf.distance(np.array([[-50.0, 0, 0], [0, 0, 100.0]]))))


def test_path_is_a_chain_of_neighbours_of_the_right_length():
    rng = np.random.default_rng(5)
    states = random_states(rng, (20, 20, 3), p_occ=0.2, p_unk=0.0)
    states[0, 0, 1] = FREE
    voxel = 0.5
    start = ORIGIN + 0.5 * voxel + np.array([0, 0, voxel])
    cf = CostField.compute(ORIGIN, states, voxel, start, clearance=0.0)
    reach = np.argwhere(np.isfinite(cf.costs))
    far = reach[np.argmax(cf.costs[tuple(reach.T)])]
    goal = ORIGIN + (far + 0.5) * voxel
    path = cf.path(goal)
    assert path is not None
    np.testing.assert_allclose(path[0], start)
    np.testing.assert_allclose(path[-1], goal)
    steps = np.diff(path, axis=0) / voxel
    assert np.all(np.abs(steps).max(axis=1) == pytest.approx(1.0))  # 26-neighbours
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).sum() == pytest.approx(
        cf.distance(goal[None])[0])
    cells = np.floor((path - ORIGIN) / voxel).astype(int)
    assert np.all(states[tuple(cells.T)] == FREE)
    # depth = number of steps
    flat = np.ravel_multi_index(far, states.shape)
    assert cf.depth()[flat] == len(path) - 1
    t = cf.ancestor_tables(3)
    assert t[2][flat] == t[1][t[1][flat]] == cf.parent[cf.parent[cf.parent[cf.parent[flat]]]]


def test_obstacles_are_inflated_by_the_clearance():
    states = np.full((21, 21, 1), FREE, dtype=np.int8)
    states[10, 10, 0] = OCCUPIED
    voxel = 0.1
    cf = CostField.compute(ORIGIN, states, voxel, ORIGIN + 0.05, clearance=0.35)
    idx = np.argwhere(np.ones(states.shape, bool))
    d_obs = np.linalg.norm(idx - [10, 10, 0], axis=1) * voxel
    reachable = np.isfinite(cf.costs[tuple(idx.T)])
    assert not reachable[d_obs <= 0.35].any()
    assert reachable[d_obs > 0.35].all()
    ok = traversable_mask(states, voxel, 0.35)
    assert ok.sum() == (d_obs > 0.35).sum()


@pytest.mark.parametrize("voxel,clearance", [(0.4, 0.75), (0.4, 0.55), (0.2, 0.4), (0.2, 0.75),
                                              (0.3, 0.3), (0.1, 0.35)])
def test_inflation_equals_the_distance_transform_definition(voxel, clearance):
    """Shifted ORs (small balls) and the EDT (large ones) give the same voxels: FREE and
    farther than the clearance from every OCCUPIED centre, walls of the crop not counted."""
    rng = np.random.default_rng(int(voxel * 100 + clearance * 10))
    for _ in range(20):
        shape = tuple(rng.integers(1, 16, 3))
        states = rng.choice(np.array([UNKNOWN, FREE, OCCUPIED], np.int8), shape,
                            p=[0.2, 0.72, 0.08])
        occ = states == OCCUPIED
        expect = states == FREE
        if occ.any():
            expect &= ndimage.distance_transform_edt(~occ, sampling=voxel) > clearance
        np.testing.assert_array_equal(traversable_mask(states, voxel, clearance), expect)


def test_unknown_blocks_unless_allowed():
    states = np.full((10, 3, 1), FREE, dtype=np.int8)
    states[5, :, 0] = UNKNOWN  # a wall of unknown
    start, goal = ORIGIN + [0.05, 0.05, 0.05], ORIGIN + [0.95, 0.05, 0.05]
    cf = CostField.compute(ORIGIN, states, 0.1, start, clearance=0.0)
    assert cf.path(goal) is None and np.isinf(cf.distance(goal[None])[0])
    cf = CostField.compute(ORIGIN, states, 0.1, start, clearance=0.0, allow_unknown=True)
    assert cf.distance(goal[None])[0] == pytest.approx(0.9)


def test_max_cost_marks_far_cells_unreachable():
    states = np.full((30, 1, 1), FREE, dtype=np.int8)
    cf = CostField.compute(ORIGIN, states, 0.1, ORIGIN + 0.05, clearance=0.0, max_cost=1.0)
    d = cf.distance(ORIGIN + np.array([[0.55, 0.05, 0.05], [1.55, 0.05, 0.05]]))
    assert d[0] == pytest.approx(0.5) and np.isinf(d[1])


def test_start_in_the_inflated_zone_snaps_and_outside_is_unreachable():
    states = np.full((20, 20, 1), FREE, dtype=np.int8)
    states[5, 5, 0] = OCCUPIED
    start = ORIGIN + (np.array([6, 5, 0]) + 0.5) * 0.1  # 0.1 m from the obstacle
    cf = CostField.compute(ORIGIN, states, 0.1, start, clearance=0.15)
    assert cf.start_index is not None
    assert np.linalg.norm(cf.start_index - [6, 5, 0]) * 0.1 <= 0.25
    assert np.isfinite(cf.distance(ORIGIN + [[1.5, 1.5, 0.05]])).all()
    cf = CostField.compute(ORIGIN, states, 0.1, ORIGIN - 5.0, clearance=0.15)
    assert cf.start_index is None and np.all(np.isinf(cf.costs))
    assert cf.path(ORIGIN + 0.05) is None


def test_bad_start_raises():
    states = np.full((4, 4, 4), FREE, dtype=np.int8)
    with pytest.raises(ValueError, match="start"):
        CostField.compute(ORIGIN, states, 0.1, np.array([np.nan, 0, 0]), clearance=0.0)
    with pytest.raises(ValueError, match="states"):
        CostField.compute(ORIGIN, states[0], 0.1, ORIGIN, clearance=0.0)


def test_coarse_pooling_is_conservative():
    s = np.full((4, 4, 2), FREE, dtype=np.int8)
    s[0, 0, 0] = OCCUPIED
    s[3, 3, 1] = UNKNOWN
    s[2, 0, 0] = OCCUPIED
    s[2, 1, 1] = UNKNOWN
    p = _pool(s, 2)
    assert p.shape == (2, 2, 1)
    assert p[0, 0, 0] == OCCUPIED and p[1, 1, 0] == UNKNOWN
    assert p[1, 0, 0] == OCCUPIED  # occupied wins over unknown
    assert p[0, 1, 0] == FREE
    odd = _pool(np.full((3, 3, 3), FREE, dtype=np.int8), 2)
    assert odd.shape == (2, 2, 2) and odd[0, 0, 0] == FREE and odd[1, 1, 1] == UNKNOWN
    # whatever the coarse search reaches, the fine search reaches too
    rng = np.random.default_rng(9)
    states = random_states(rng, (40, 40, 4), p_occ=0.03, p_unk=0.0)
    states[:4, :4] = FREE
    start = ORIGIN + 0.3
    fine = CostField.compute(ORIGIN, states, 0.2, start, clearance=0.0)
    coarse = CostField.compute(ORIGIN, states, 0.2, start, clearance=0.0, coarsen=2)
    assert coarse.voxel == pytest.approx(0.4)
    pts = ORIGIN + rng.uniform(0, 8, (200, 3)) * [1, 1, 0.1]
    ok = np.isfinite(coarse.distance(pts))
    assert ok.sum() > 50
    assert np.all(np.isfinite(fine.distance(pts)[ok]))
