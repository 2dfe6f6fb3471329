"""Paths on the inflated map: around obstacles with clearance, never through unknown
unless allowed, shortcut, blockage checks and replanning."""

import numpy as np
import pytest

from fp_flight.control.paths import (
    DenseCrop,
    Replanner,
    path_blocked,
    plan_path,
    remaining_path,
    shortcut,
)
from fp_flight.control.search import traversable_mask
from fp_flight.perception import FREE, OCCUPIED, UNKNOWN, VoxelMap

V = 0.2
CLEAR = 0.35


def hall(gap_state=FREE):
    """10 x 8 x 2 m, free, a full-height wall at x in [4, 4.4) with two gaps:
    a near one at y in [1.6, 2.8) (state ``gap_state``) and a far one at y in [6, 7.2)."""
    s = np.full((50, 40, 10), FREE, np.int8)
    s[20:22, :, :] = OCCUPIED
    s[20:22, 8:14, :] = gap_state
    s[20:22, 30:36, :] = FREE
    return DenseCrop(np.zeros(3), s, V)


def occupied_centres(crop):
    return np.argwhere(crop.states == OCCUPIED) * V + V / 2 + crop.origin


def samples(path, step=0.02):
    out = [a + np.linspace(0, 1, max(int(np.linalg.norm(b - a) / step), 1) + 1)[:, None] * (b - a)
           for a, b in zip(path[:-1], path[1:], strict=True)]
    return np.vstack(out)


def states_at(crop, pts):
    idx = np.floor((pts - crop.origin) / crop.voxel).astype(int)
    return crop.states[idx[:, 0], idx[:, 1], idx[:, 2]]


def test_path_goes_through_the_gap_with_clearance():
    crop = hall()
    start, goal = np.array([1.0, 1.0, 1.0]), np.array([8.0, 1.0, 1.0])
    path = plan_path(crop, start, goal, CLEAR)
    assert path is not None
    assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
    pts = samples(path)
    occ = occupied_centres(crop)
    d = np.min(np.linalg.norm(pts[:, None, :] - occ[None, ::7], axis=2), axis=1)
    assert d.min() >= CLEAR - V * np.sqrt(3) / 2  # cell centres keep the clearance
    assert len(path) <= 6  # shortcut: a handful of corners, not a staircase of voxels
    assert not path_blocked(crop, path, CLEAR)


def test_unknown_is_not_crossed_unless_allowed():
    crop = hall(gap_state=UNKNOWN)
    start, goal = np.array([1.0, 2.2, 1.0]), np.array([8.0, 2.2, 1.0])
    safe = plan_path(crop, start, goal, CLEAR)
    assert safe is not None
    assert not np.any(states_at(crop, samples(safe)) == UNKNOWN)
    assert samples(safe)[:, 1].max() > 6.0  # it used the far gap
    risky = plan_path(crop, start, goal, CLEAR, allow_unknown=True)
    assert risky is not None
    assert np.any(states_at(crop, samples(risky)) == UNKNOWN)
    assert np.linalg.norm(np.diff(risky, axis=0), axis=1).sum() < np.linalg.norm(
        np.diff(safe, axis=0), axis=1).sum()


def test_unreachable_goal_gives_none():
    crop = hall()
    crop.states[20:22, :, :] = OCCUPIED  # close both gaps
    assert plan_path(crop, np.array([1.0, 1.0, 1.0]), np.array([8.0, 1.0, 1.0]), CLEAR) is None
    assert plan_path(crop, np.array([1.0, 1.0, 1.0]), np.array([np.nan, 1.0, 1.0]), CLEAR) is None


def test_path_blocked_sees_new_obstacles():
    crop = hall()
    straight = np.array([[1.0, 1.0, 1.0], [8.0, 1.0, 1.0]])
    assert path_blocked(crop, straight, CLEAR)
    path = plan_path(crop, np.array([1.0, 1.0, 1.0]), np.array([8.0, 1.0, 1.0]), CLEAR)
    assert not path_blocked(crop, path, CLEAR)
    crop.states[20:22, 8:14, :] = OCCUPIED  # the map now shows the gap closed
    assert path_blocked(crop, path, CLEAR)


def test_shortcut_never_breaks_line_of_sight():
    crop = hall()
    ok = traversable_mask(crop.states, V, CLEAR)
    zigzag = np.array([[1.0, 1.0, 1.0], [2.0, 1.5, 1.0], [3.0, 2.2, 1.0], [4.2, 2.2, 1.0],
                       [5.2, 2.2, 1.0], [6.0, 1.5, 1.0], [8.0, 1.0, 1.0]])
    out = shortcut(zigzag, ok, crop.origin, V)
    assert len(out) < len(zigzag)
    assert not path_blocked(crop, out, CLEAR, ignore_radius=0.0)


def test_remaining_path_starts_at_the_projection():
    path = np.array([[0.0, 0, 1], [4, 0, 1], [4, 4, 1]])
    rest = remaining_path(path, np.array([4.1, 1.0, 1.0]))
    assert np.allclose(rest, [[4, 1, 1], [4, 4, 1]])


def test_replanner_replans_only_when_needed():
    crop = hall()
    rp = Replanner(clearance=CLEAR)
    start, goal = np.array([1.0, 1.0, 1.0]), np.array([8.0, 1.0, 1.0])
    assert rp.update(crop, start, goal) and rp.path is not None
    assert not rp.update(crop, start, goal)  # nothing changed
    first = rp.path.copy()
    crop.states[20:22, 8:14, :] = OCCUPIED  # near gap closes
    assert rp.update(crop, start, goal)
    assert rp.path is not None and not np.array_equal(first, rp.path)
    assert rp.update(crop, start, np.array([8.0, 7.0, 1.0]))  # new target
    assert rp.replans == 3


def test_works_on_the_real_voxel_map():
    m = VoxelMap(voxel=V)
    # a scan from (1, 1, 1): a wall of returns at x = 6 (y in -2..4, z in 0..2)
    yy, zz = np.meshgrid(np.arange(-2.0, 4.0, 0.05), np.arange(0.0, 2.0, 0.05))
    wall = np.stack([np.full(yy.size, 6.0), yy.ravel(), zz.ravel()], axis=1)
    m.integrate(np.array([1.0, 1.0, 1.0]), wall, 10.0)
    start, goal = np.array([1.0, 1.0, 1.0]), np.array([4.0, 2.0, 1.0])
    path = plan_path(m, start, goal, CLEAR)
    assert path is not None
    assert np.all(m.query(samples(path)) == FREE)
    behind = np.array([7.0, 1.0, 1.0])  # unknown space behind the wall
    assert plan_path(m, start, behind, CLEAR) is None
    assert path_blocked(m, np.array([start, behind]), CLEAR)


@pytest.mark.parametrize("coarsen", [2])
def test_coarse_search_keeps_most_of_the_clearance(coarsen):
    # coarse cells measure clearance between coarse centres: up to one fine voxel is lost
    crop = hall()
    path = plan_path(crop, np.array([1.0, 1.0, 1.0]), np.array([8.0, 1.0, 1.0]), CLEAR,
                     coarsen=coarsen)
    assert path is not None and not path_blocked(crop, path, CLEAR - V)


def test_path_read_from_an_existing_search():
    from fp_flight.control.paths import path_on_field
    from fp_flight.control.search import CostField

    crop = hall()
    start = np.array([1.0, 1.0, 1.0])
    cf = CostField.compute(crop.origin, crop.states, V, start, CLEAR)
    path = path_on_field(cf, crop, start, np.array([8.0, 1.0, 1.0]), CLEAR)
    assert path is not None and not path_blocked(crop, path, CLEAR)
    assert np.allclose(path, plan_path(crop, start, np.array([8.0, 1.0, 1.0]), CLEAR))
    # a goal just inside the inflated wall: the path ends next to it, never inside
    near_wall = np.array([3.85, 4.0, 1.0])  # its cell centre is 0.2 m from the wall
    path = path_on_field(cf, crop, start, near_wall, CLEAR)
    assert path is not None and np.linalg.norm(path[-1] - near_wall) < 2 * V
    assert not path_blocked(crop, path, CLEAR)
    assert path_on_field(cf, crop, start, np.array([4.2, 4.0, 1.0]), CLEAR) is None  # in the wall
