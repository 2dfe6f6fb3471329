"""Frontier tracker: equals a brute-force dense computation, incrementally, inside the
region only, with directions that point at unknown space."""

import numpy as np
import pytest

from fp_flight.perception import FREE, UNKNOWN, FrontierTracker, VoxelMap

V = 0.2
LO, HI = np.array([-3.0, -3.0, 0.5]), np.array([3.0, 3.0, 2.5])


def brute_force(m, lo, hi):
    """Frontiers from a dense crop: FREE with an UNKNOWN 6-neighbour, both in the region."""
    origin, s = m.dense(lo, hi)
    pad = np.pad(s, 1, constant_values=FREE)  # outside the region never counts as unknown
    unknown = [
        pad[:-2, 1:-1, 1:-1],
        pad[2:, 1:-1, 1:-1],
        pad[1:-1, :-2, 1:-1],
        pad[1:-1, 2:, 1:-1],
        pad[1:-1, 1:-1, :-2],
        pad[1:-1, 1:-1, 2:],
    ]
    front = (s == FREE) & np.any([u == UNKNOWN for u in unknown], axis=0)
    return origin + (np.argwhere(front) + 0.5) * V


def as_set(points):
    return {tuple(x) for x in np.round(np.asarray(points) / V - 0.5).astype(int).tolist()}


def random_scan(rng, origin, n=800, r=(0.5, 3.5)):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return origin + d * rng.uniform(*r, (n, 1))


def test_incremental_frontiers_equal_brute_force_each_step():
    rng = np.random.default_rng(3)
    m = VoxelMap(V)
    ft = FrontierTracker(m, (LO - [0, 0, 0.5], HI), z_band=(0.5, 2.5))
    for step in range(6):
        o = np.array([-2.0 + 0.8 * step, 0.3 * step - 1.0, 1.5])
        m.integrate(o, random_scan(rng, o), max_range=3.0)
        f, _ = ft.update()
        expect = brute_force(m, LO, HI)
        assert len(f) > 0
        assert as_set(f) == as_set(expect)
        assert len(f) == len(expect)  # no duplicates
    # a fresh tracker on the final map agrees with the incremental one
    fresh = FrontierTracker(m, (LO, HI)).update().positions
    assert as_set(fresh) == as_set(ft.frontiers)


def test_frontiers_stay_inside_region_and_directions_point_at_unknown():
    rng = np.random.default_rng(4)
    m = VoxelMap(V)
    o = np.array([0.1, 0.2, 1.5])
    m.integrate(o, random_scan(rng, o, 2000, (0.5, 6.0)), max_range=6.0)
    ft = FrontierTracker(m, (LO, HI))
    f, dirs = ft.update()
    assert np.array_equal(dirs, ft.unknown_directions)
    assert np.all(f >= LO) and np.all(f <= HI)
    dirs = ft.unknown_directions
    assert dirs.shape == f.shape
    assert np.allclose(np.linalg.norm(dirs, axis=1), 1.0)
    # one voxel along the dominant axis of the direction is unknown for every frontier
    axis = np.argmax(np.abs(dirs), axis=1)
    step = np.zeros_like(f)
    step[np.arange(len(f)), axis] = np.sign(dirs[np.arange(len(f)), axis]) * V
    assert np.all(m.query(f + step) == UNKNOWN)
    assert np.array_equal(ft.normals, dirs)


def test_no_change_means_no_work_and_same_result():
    rng = np.random.default_rng(5)
    m = VoxelMap(V)
    o = np.array([0.0, 0.0, 1.5])
    m.integrate(o, random_scan(rng, o), 3.0)
    ft = FrontierTracker(m, (LO, HI))
    first = ft.update().positions.copy()
    again = ft.update().positions
    assert ft.last_blocks == 0
    assert np.array_equal(first, again)


def test_fully_known_region_has_no_frontiers():
    m = VoxelMap(V)
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([1.6, 1.6, 1.6])
    # carve a small box completely free: rays from its centre to beyond every face
    o = np.array([0.8, 0.8, 0.8])
    g = np.stack(np.meshgrid(*[np.linspace(-3, 3, 61)] * 3, indexing="ij"), -1).reshape(-1, 3)
    m.integrate(o, o + g[np.abs(g).max(1) > 2.9], max_range=5.0)
    ft = FrontierTracker(m, (lo, hi))
    assert len(ft.update().positions) == 0
    assert len(FrontierTracker(m, (lo - 3.5, hi + 3.5)).update().positions) > 0


def test_bad_region_rejected():
    with pytest.raises(ValueError):
        FrontierTracker(VoxelMap(V), (np.ones(3), np.zeros(3)))
