"""Pooling and merging viewpoints from several drones."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import cdist

from fp_flight.fp.merge import ViewpointSet, merge_viewpoints


def vs(pos, gains, source):
    pos = np.asarray(pos, dtype=float)
    return ViewpointSet(pos, np.arange(len(pos), dtype=float), np.asarray(gains, float),
                        np.full(len(pos), source))


def test_duplicates_keep_the_max_gain_member():
    own = vs([[0, 0, 1], [10, 0, 1]], [5.0, 1.0], source=0)
    peer = vs([[0.2, 0, 1], [20, 0, 1]], [9.0, 2.0], source=1)
    m = merge_viewpoints([own, peer], radius=0.5)
    v = m.viewpoints
    assert len(v) == 3
    np.testing.assert_allclose(v.positions, [[10, 0, 1], [0.2, 0, 1], [20, 0, 1]])
    assert v.gains.tolist() == [1.0, 9.0, 2.0] and v.source.tolist() == [0, 1, 1]
    assert m.kept.tolist() == [1, 2, 3]
    assert m.group.tolist() == [1, 0, 1, 2]


def test_chain_is_one_group_and_ties_keep_the_first():
    chain = vs([[0, 0, 0], [0.4, 0, 0], [0.8, 0, 0], [5, 5, 5]], [3.0, 3.0, 3.0, 1.0], 2)
    m = merge_viewpoints([chain], radius=0.5)
    assert len(m.viewpoints) == 2 and m.kept.tolist() == [0, 3]


def test_corrupt_rows_are_dropped_and_empty_input():
    bad = vs([[np.nan, 0, 0], [1, 1, 1], [2, 2, 2]], [1.0, np.inf, 4.0], 1)
    m = merge_viewpoints([bad], radius=0.5)
    assert m.kept.tolist() == [2] and m.group.tolist() == [-1, -1, 0]
    assert len(merge_viewpoints([], 1.0).viewpoints) == 0
    assert len(merge_viewpoints([ViewpointSet.empty()], 1.0).viewpoints) == 0
    # radius 0 keeps even exact duplicates
    dup = vs([[1, 1, 1], [1, 1, 1]], [1.0, 2.0], 0)
    assert len(merge_viewpoints([dup], 0.0).viewpoints) == 2


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 150), radius=st.floats(0.05, 3.0))
def test_property_merge(seed, n, radius):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 10, (n, 3))
    gains = rng.uniform(0, 5, n)
    a, b = vs(pos[: n // 2], gains[: n // 2], 0), vs(pos[n // 2:], gains[n // 2:], 1)
    m = merge_viewpoints([a, b], radius)
    v = m.viewpoints
    # every row has a group whose kept member has the group's max gain; linked rows share one
    assert np.all(m.group >= 0) and m.group.max() == len(v) - 1
    for grp in range(len(v)):
        members = np.flatnonzero(m.group == grp)
        assert v.gains[grp] == gains[members].max()
    d = cdist(pos, pos)
    np.fill_diagonal(d, np.inf)
    linked = d < radius
    assert np.all(m.group[np.nonzero(linked)[0]] == m.group[np.nonzero(linked)[1]])
    assert len(v) <= n
