"""filter_scan drops and counts bad points; never raises."""

import numpy as np

from fp_flight.perception import filter_scan


def test_counts_every_kind_of_bad_point():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(1000, 3))
    p = d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(1.0, 9.0, (1000, 1))
    t = np.linspace(0, 0.099, 1000)
    p[0] = [np.nan, 0, 0]
    p[1] = [np.inf, 1, 1]
    t[2] = np.nan
    t[3] = -0.01
    p[4] = [0.1, 0, 0]  # too near
    p[5] = [20.0, 0, 0]  # beyond range
    p[11], t[11] = p[10], t[10]  # duplicated record
    p[12], t[12] = p[10], t[10]  # and again
    t[21] = t[20]  # same time, other point: kept (several lasers fire at once)
    clean, c = filter_scan(p, t, 0.3, 10.0)
    assert (c.nonfinite, c.bad_time, c.too_near, c.beyond_range, c.duplicates) == (3, 1, 1, 1, 2)
    assert c.kept == 1000 - 8 == len(clean)
    assert c.dropped == 7
    assert np.all(np.isfinite(clean.points)) and np.all(clean.times >= 0)
    r = np.linalg.norm(clean.points, axis=1)
    assert r.min() >= 0.3 and r.max() <= 10.0
    assert np.allclose(clean.beyond, [[20.0, 0, 0]])
    assert np.any(np.all(clean.points == p[20], axis=1)) and np.any(
        np.all(clean.points == p[21], axis=1)
    )


def test_empty_and_malformed_inputs():
    clean, c = filter_scan(np.zeros((0, 3)), np.zeros(0), 0.3, 10.0)
    assert len(clean) == 0 and c.total == 0
    clean, c = filter_scan(np.zeros((5, 2)), np.zeros(5), 0.3, 10.0)
    assert len(clean) == 0 and c.nonfinite == 5
    clean, c = filter_scan(np.ones((4, 3)), np.zeros(3), 0.3, 10.0)
    assert len(clean) == 0 and c.total == 4
    clean, c = filter_scan(np.full((3, 3), np.nan), np.zeros(3), 0.3, 10.0)
    assert len(clean) == 0 and c.nonfinite == 3


def test_duplicates_found_in_unsorted_times_and_across_the_scan():
    rng = np.random.default_rng(2)
    p = rng.uniform(-5, 5, (500, 3))
    t = rng.uniform(0, 0.1, 500)
    p[400], t[400] = p[3], t[3]  # a repeat far from its original, times unsorted
    p[401], t[401] = p[3], t[3]
    p[402], t[402] = p[5] + [0, 0, 1e-6], t[5]  # same time, different point: kept
    clean, c = filter_scan(p, t, 0.0, 100.0)
    assert c.duplicates == 2 and c.kept == 498
    s = np.argsort(t, kind="stable")
    _, c_sorted = filter_scan(p[s], t[s], 0.0, 100.0)
    assert c_sorted.duplicates == 2
