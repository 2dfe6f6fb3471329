"""Compiled ray carving and block kernels against plain-Python references: the unchecked
fast path equals a walk checked at every step (rays ending on voxel corners and at the grid
edge included), ray ends, bounding boxes, and the map's block passes vs numpy."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fp_flight.perception import FREE, OCCUPIED, UNKNOWN, VoxelMap
from fp_flight.perception.ray_carving import (
    MARK_FREE,
    MARK_HIT,
    bounding_box,
    carve_rays,
    ray_ends,
)

SHAPE = (16, 16, 8)


def reference_carve(origin, ends, is_hit, shape):
    """Amanatides-Woo with a bounds check at every step (same float operations)."""
    grid = np.zeros(shape, np.int8)
    visits = 0
    o = [float(c) for c in origin]
    for e, hit in zip(ends.tolist(), is_hit.tolist(), strict=True):
        c = [int(np.floor(v)) for v in o]
        end = [int(np.floor(v)) for v in e]
        d = [e[a] - o[a] for a in range(3)]
        s = [1 if d[a] > 0 else -1 for a in range(3)]
        td = [abs(1.0 / d[a]) if d[a] != 0 else 1e30 for a in range(3)]
        tm = [((c[a] + (s[a] > 0)) - o[a]) / d[a] if d[a] != 0 else 1e30 for a in range(3)]
        n = sum(abs(end[a] - c[a]) for a in range(3)) + (0 if hit else 1)
        for _ in range(n):
            if all(0 <= c[a] < shape[a] for a in range(3)):
                grid[c[0], c[1], c[2]] = MARK_FREE
                visits += 1
            if tm[0] <= tm[1] and tm[0] <= tm[2]:
                a = 0
            elif tm[1] <= tm[2]:
                a = 1
            else:
                a = 2
            c[a] += s[a]
            tm[a] += td[a]
    for e, hit in zip(ends.tolist(), is_hit.tolist(), strict=True):
        c = [int(np.floor(v)) for v in e]
        if hit and all(0 <= c[a] < shape[a] for a in range(3)):
            grid[c[0], c[1], c[2]] = MARK_HIT
            visits += 1
    return grid, visits


# ends anywhere in and around the grid, often on voxel corners/faces (exact ties)
coord = st.one_of(
    st.floats(-1.5, 17.5, allow_nan=False),
    st.integers(-1, 17).map(float),
    st.integers(-2, 34).map(lambda k: k / 2.0),
)
end = st.tuples(coord, coord, coord)


@settings(max_examples=150, deadline=None)
@given(
    st.tuples(st.floats(0.5, 15.5), st.floats(0.5, 15.5), st.floats(0.5, 7.5)),
    st.lists(st.tuples(end, st.booleans()), min_size=1, max_size=40),
)
def test_carve_equals_a_walk_checked_at_every_step(origin, rays):
    o = np.array(origin)
    ends = np.array([r[0] for r in rays])
    hit = np.array([r[1] for r in rays])
    keep = np.linalg.norm(ends - o, axis=1) > 1e-9
    ends, hit = ends[keep], hit[keep]
    grid = np.zeros(SHAPE, np.int8)
    visits = carve_rays(o, ends, hit, grid)
    ref, ref_visits = reference_carve(o, ends, hit, SHAPE)
    assert np.array_equal(grid, ref)
    assert visits == ref_visits


def test_carve_marks_a_straight_ray_and_skips_voxels_outside():
    grid = np.zeros(SHAPE, np.int8)
    o = np.array([0.5, 0.5, 0.5])
    visits = carve_rays(
        o, np.array([[20.5, 0.5, 0.5], [4.5, 0.5, 0.5]]), np.array([True, True]), grid
    )
    assert list(grid[:, 0, 0]) == [MARK_FREE] * 4 + [MARK_HIT] + [MARK_FREE] * 11
    assert np.count_nonzero(grid) == 16
    assert visits == 16 + 4 + 1  # the first ray's hit end lies outside the grid


def test_ray_ends_drop_bad_rays_and_cut_long_ones():
    o = np.array([1.0, 2.0, 3.0])
    vec = np.array([[3.0, 4.0, 0.0], [np.nan, 0, 0], [0, 0, 0], [0.0, 0.0, 1.0]])
    dist = np.sqrt(np.einsum("ij,ij->i", vec, vec))
    ends, hit = ray_ends(o, vec, dist, 2.5)
    assert np.allclose(ends, [[1.0 + 1.5, 2.0 + 2.0, 3.0], [1.0, 2.0, 4.0]])
    assert list(hit) == [False, True]


def test_bounding_box_matches_numpy():
    p = np.random.default_rng(3).normal(size=(1000, 3))
    lo, hi = bounding_box(p)
    assert np.array_equal(lo, p.min(0)) and np.array_equal(hi, p.max(0))


def test_block_passes_match_numpy_over_scattered_blocks():
    """Dense crops and centre lists from the compiled block passes equal a numpy rebuild
    from point queries, for a crop not aligned to blocks and negative coordinates."""
    rng = np.random.default_rng(7)
    m = VoxelMap(0.2)
    for _ in range(3):
        o = rng.uniform(-3, 3, 3)
        d = rng.normal(size=(2000, 3))
        m.integrate(
            o, o + d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(0.3, 5, (2000, 1)), 4.0
        )
    lo, hi = np.array([-2.33, -4.1, -1.05]), np.array([3.71, 1.9, 2.26])
    origin, states = m.dense(lo, hi)
    grid = np.stack(np.meshgrid(*[np.arange(s) for s in states.shape], indexing="ij"), -1)
    centres = origin + (grid.reshape(-1, 3) + 0.5) * 0.2
    ref = m.query(centres)
    assert np.array_equal(states.reshape(-1), ref)
    assert {FREE, OCCUPIED, UNKNOWN} <= set(np.unique(ref).tolist())
    known = m.known_centers(lo, hi)
    occ = m.occupied_centers(lo, hi)
    key = lambda p: set(map(tuple, np.round(p / 0.2 - 0.5).astype(int).tolist()))  # noqa: E731
    assert key(known) == key(centres[ref != UNKNOWN])
    assert key(occ) == key(centres[ref == OCCUPIED])
    assert len(key(known)) == len(known)
    everything = m.known_centers()
    assert len(everything) > len(known) and np.all(m.query(everything) != UNKNOWN)
