"""DenseMirror: every crop equals the map's own dense crop, after scans and peers' merges,
inside the mirrored region (from the mirror) and outside it (from the map)."""

import numpy as np

from fp_flight.control.dense_mirror import DenseMirror
from fp_flight.control.paths import crop_of
from fp_flight.perception import VoxelMap

V = 0.2
LO, HI = np.array([-3.1, -2.9, 0.0]), np.array([3.3, 3.0, 2.5])


def random_scan(rng, origin, n=600, r=(0.5, 4.0)):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return origin + d * rng.uniform(*r, (n, 1))


def assert_same(a, b):
    (oa, sa), (ob, sb) = a, b
    np.testing.assert_allclose(oa, ob)
    assert sa.dtype == sb.dtype and sa.shape == sb.shape
    np.testing.assert_array_equal(sa, sb)


def test_mirror_equals_map_dense_after_scans_and_merges():
    rng = np.random.default_rng(5)
    m, peer = VoxelMap(V, source_id=0), VoxelMap(V, source_id=1)
    mirror = DenseMirror(m, LO, HI)
    assert mirror.refresh().shape == m.dense(LO, HI)[1].shape
    for step in range(5):
        o = np.array([-2.0 + step, 0.5 * step - 1.0, 1.2])
        m.integrate(o, random_scan(rng, o), max_range=3.5)
        peer.integrate(-o, random_scan(rng, -o), max_range=3.5)
        if step % 2:
            m.merge(peer.delta_since(0))
        assert_same(mirror.dense(LO, HI), m.dense(LO, HI))
        sub_lo, sub_hi = np.array([-1.05, 0.3, 0.5]), np.array([2.0, 2.7, 1.9])
        assert_same(mirror.dense(sub_lo, sub_hi), m.dense(sub_lo, sub_hi))
    assert (mirror.dense(LO, HI)[1] > 0).sum() > 1000  # the scans did reach the region
    assert mirror.blocks_copied > 0


def test_outside_region_comes_from_the_map_and_crops_are_copies():
    rng = np.random.default_rng(1)
    m = VoxelMap(V)
    mirror = DenseMirror(m, LO, HI)
    m.integrate(np.array([0.0, 0.0, 1.0]), random_scan(rng, np.array([0.0, 0.0, 1.0])), 3.5)
    wide_lo, wide_hi = LO - 1.0, HI
    assert_same(mirror.dense(wide_lo, wide_hi), m.dense(wide_lo, wide_hi))
    empty = mirror.dense(HI, LO)
    assert empty[1].size == 0
    crop = crop_of(mirror, LO, HI)
    crop.states[...] = 2  # the caller owns its crop: the mirror is untouched
    assert_same(mirror.dense(LO, HI), m.dense(LO, HI))


def test_unchanged_map_copies_nothing():
    rng = np.random.default_rng(2)
    m = VoxelMap(V)
    m.integrate(np.zeros(3) + 1, random_scan(rng, np.zeros(3) + 1), 3.5)
    mirror = DenseMirror(m, LO, HI)
    mirror.dense(LO, HI)
    mirror.dense(LO, HI)
    assert mirror.blocks_copied == 0
