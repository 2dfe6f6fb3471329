"""Viewpoint generation: one pose per frontier, in free space with clearance, facing unknown."""

import numpy as np
import pytest

from fp_flight.fp.viewpoints import viewpoints_in_crop
from tests.fixtures.synthetic_forest import partial_forest, simple_frontiers

FREE, OCCUPIED, UNKNOWN = 1, 2, 0
ORIGIN = np.zeros(3)


def corridor():
    """10 x 4 x 2 m at 0.1 m: free for x < 6 m, unknown beyond."""
    s = np.full((100, 40, 20), FREE, dtype=np.int8)
    s[60:] = UNKNOWN
    return s


def test_backs_off_from_the_unknown_and_faces_it():
    s = corridor()
    f = np.array([[5.95, 2.0, 1.0]])
    vp = viewpoints_in_crop(ORIGIN, s, 0.1, f, np.array([[1.0, 0, 0]]), 0.3, (0.5, 1.5))
    assert len(vp) == 1 and vp.frontier_index.tolist() == [0]
    np.testing.assert_allclose(vp.positions[0], [4.95, 2.0, 1.0])
    assert vp.yaws[0] == pytest.approx(0.0)
    # towards -y: yaw = -pi/2, position shifted +y
    vp = viewpoints_in_crop(ORIGIN, s, 0.1, f, np.array([[0, -1.0, 0]]), 0.3, (0.5, 1.5))
    np.testing.assert_allclose(vp.positions[0], [5.95, 3.0, 1.0])
    assert vp.yaws[0] == pytest.approx(-np.pi / 2)


def test_skips_a_candidate_without_clearance():
    s = corridor()
    s[49, 20, 10] = OCCUPIED  # 1.0 m behind the frontier: the first candidate is blocked
    f = np.array([[5.95, 2.05, 1.05]])
    vp = viewpoints_in_crop(ORIGIN, s, 0.1, f, np.array([[1.0, 0, 0]]), 0.3, (0.5, 1.5))
    np.testing.assert_allclose(vp.positions[0], [5.35, 2.05, 1.05])  # the 0.6 m back-off


def test_altitude_band_and_vertical_direction():
    s = corridor()
    f = np.array([[3.0, 2.0, 1.95], [3.0, 2.0, 1.0]])
    u = np.array([[1.0, 0, 1.0], [0, 0, 1.0]])  # mostly up; straight up
    vp = viewpoints_in_crop(ORIGIN, s, 0.1, f, u, 0.3, (0.5, 1.2))
    assert vp.positions[:, 2].max() <= 1.2
    np.testing.assert_allclose(vp.positions[0], [2.0, 2.0, 1.2])
    np.testing.assert_allclose(vp.positions[1], [3.0, 2.0, 1.0])
    assert vp.yaws[1] == 0.0


def test_no_viewpoint_when_every_candidate_is_blocked_or_outside():
    s = corridor()
    s[:60, :, :] = OCCUPIED
    f = np.array([[5.95, 2.0, 1.0], [50.0, 2.0, 1.0]])
    vp = viewpoints_in_crop(ORIGIN, s, 0.1, f, np.array([[1.0, 0, 0]] * 2), 0.3, (0.5, 1.5))
    assert len(vp) == 0 and vp.positions.shape == (0, 3)


def test_bad_input():
    s = corridor()
    with pytest.raises(ValueError, match="frontiers"):
        viewpoints_in_crop(ORIGIN, s, 0.1, np.array([[np.nan, 0, 0]]), np.ones((1, 3)), 0.3,
                            (0.5, 1.5))
    with pytest.raises(ValueError, match="unknown_dirs"):
        viewpoints_in_crop(ORIGIN, s, 0.1, np.zeros((2, 3)), np.ones((1, 3)), 0.3, (0.5, 1.5))


def test_forest_viewpoints_are_free_with_clearance():
    f = partial_forest(size=20.0, seen_radius=5.0, density=0.2, seed=3)
    c, d = simple_frontiers(f.origin, f.states, f.voxel)
    vp = viewpoints_in_crop(f.origin, f.states, f.voxel, c, d, 0.45, (0.6, 2.4))
    assert len(vp) > 0.5 * len(c)
    idx = np.floor((vp.positions - f.origin) / f.voxel).astype(int)
    assert np.all(f.states[tuple(idx.T)] == FREE)
    occ = f.origin + (np.argwhere(f.states == OCCUPIED) + 0.5) * f.voxel
    from scipy.spatial import cKDTree

    assert cKDTree(occ).query(vp.positions)[0].min() > 0.45
    # yaw points from the viewpoint to its frontier (horizontal)
    to_f = c[vp.frontier_index] - vp.positions
    ok = np.linalg.norm(to_f[:, :2], axis=1) > 0.1
    ang = np.arctan2(to_f[ok, 1], to_f[ok, 0]) - vp.yaws[ok]
    assert np.all(np.abs((ang + np.pi) % (2 * np.pi) - np.pi) < 1e-6)
