"""Information gain along routed paths: hand-made maps with answers counted by hand."""

import numpy as np
import pytest

from fp_flight.control.search import CostField
from fp_flight.fp.gain import SensorModel, gain_in_crop, unknown_blocks
from fp_flight.fp.viewpoints import viewpoints_in_crop
from fp_flight.mission import SensorConfig
from tests.fixtures.synthetic_forest import partial_forest, simple_frontiers

FREE, OCCUPIED, UNKNOWN = 1, 2, 0
O = np.zeros(3)
V = 1.0  # 1 m voxels; block = voxel makes the block approximation exact
WIDE = SensorModel(range=2.5, fov_h=360.0, fov_v_min=-90.0, fov_v_max=90.0)


def corridor_map():
    """30 x 5 x 1 cells: a free corridor along y = 2 (x = 0..29); unknown pockets at
    (10, 0) and (10, 4) (beside the corridor, mid-way) and (29, 0), (29, 4) (at the end)."""
    s = np.full((30, 5, 1), OCCUPIED, dtype=np.int8)
    s[:, 1:4, 0] = FREE
    for x in (10, 29):
        s[x, 0, 0] = s[x, 4, 0] = UNKNOWN
    return s


def gains_for(s, goals, yaws=None, sensor=WIDE, spacing=1.0):
    cf = CostField.compute(O, s, V, np.array([0.5, 2.5, 0.5]), clearance=0.0)
    goals = np.asarray(goals, dtype=float)
    yaws = np.zeros(len(goals)) if yaws is None else np.asarray(yaws, float)
    return gain_in_crop(cf, O, s, V, goals, yaws, sensor, block=V, spacing=spacing)


def test_counts_unknown_seen_along_the_path_and_at_the_viewpoint():
    s = corridor_map()
    r = gains_for(s, [[5.5, 2.5, 0.5], [20.5, 2.5, 0.5], [29.5, 2.5, 0.5]])
    # goal at x=5: its path never comes within 2.5 m of an unknown cell
    # goal at x=20: the path passes x=10 and sees both pockets there (2 m away): 2 bits
    # goal at x=29: both mid pockets on the way and both end pockets at the viewpoint: 4 bits
    assert r.gains.tolist() == [0.0, 2.0, 4.0]
    np.testing.assert_allclose(r.distances, [5.0, 20.0, 29.0])
    assert np.all(r.samples >= 2)


def test_each_cell_counts_once_and_in_bits():
    s = corridor_map()
    s[28, 1:4, 0] = UNKNOWN  # 3 more unknown cells near the end (the goal sees them)
    s[27, 1:4, 0] = FREE
    r = gains_for(s, [[27.5, 2.5, 0.5]], spacing=1.0)
    # seen from several samples but counted once: (10,0), (10,4) and the 3 new cells; the
    # end pockets (29,0), (29,4) are sqrt(2^2 + 2^2) = 2.83 m > 2.5 m from x = 27.5: unseen
    assert r.gains[0] == 5.0
    b = unknown_blocks(O, s, V, V)
    assert r.gains[0] <= b[1].sum()


def test_field_of_view_limits_what_the_viewpoint_sees():
    s = np.full((12, 12, 1), FREE, dtype=np.int8)
    s[10, 5, 0] = UNKNOWN
    cam = SensorModel(range=5.0, fov_h=90.0, fov_v_min=-90.0, fov_v_max=90.0)
    cf = CostField.compute(O, s, V, np.array([7.5, 5.5, 0.5]), clearance=0.0)
    goal = np.array([[7.5, 5.5, 0.5], [7.5, 5.5, 0.5]])
    r = gain_in_crop(cf, O, s, V, goal, np.array([0.0, np.pi]), cam, block=V)
    assert r.gains.tolist() == [1.0, 0.0]  # facing +x sees the cell 3 m ahead; facing -x not
    # vertical FoV (-7..52 deg): the cell 4 m straight above is unseen, from 5 m away
    # (38.7 deg up, 6.4 m) it is seen
    s3 = np.full((8, 5, 5), FREE, dtype=np.int8)
    s3[6, 2, 4] = UNKNOWN
    lidar = SensorModel(range=10.0)
    cf = CostField.compute(O, s3, V, np.array([1.5, 2.5, 0.5]), clearance=0.0)
    below = np.array([[6.5, 2.5, 0.5]])
    r = gain_in_crop(cf, O, s3, V, below, np.zeros(1), lidar, block=V, spacing=1.0)
    assert r.gains[0] == 1.0  # unseen from the viewpoint below it, seen on the way there
    r = gain_in_crop(cf, O, s3, V, below, np.zeros(1), lidar, block=V)  # 5 m samples
    assert r.gains[0] == 0.0  # the only path sample (x = 5.5) is too close below it
    cf = CostField.compute(O, s3, V, np.array([6.5, 2.5, 0.5]), clearance=0.0)
    r = gain_in_crop(cf, O, s3, V, np.array([[6.5, 2.5, 1.5], [1.5, 2.5, 0.5]]),
                         np.zeros(2), lidar, block=V)
    assert r.gains.tolist() == [0.0, 1.0]  # 3 m straight above: unseen; 5 m away: seen


def test_unreachable_viewpoints_gain_nothing():
    s = corridor_map()
    s[15] = OCCUPIED  # wall across the corridor
    r = gains_for(s, [[20.5, 2.5, 0.5], [100.0, 2.5, 0.5]])
    assert r.gains.tolist() == [0.0, 0.0]
    assert np.all(np.isinf(r.distances)) and r.samples.tolist() == [0, 0]
    assert gains_for(s, np.zeros((0, 3))).gains.shape == (0,)


def test_bad_input():
    s = corridor_map()
    with pytest.raises(ValueError, match="NaN"):
        gains_for(s, [[np.nan, 2.5, 0.5]])
    with pytest.raises(ValueError, match="yaws"):
        gains_for(s, [[1.5, 2.5, 0.5]], yaws=[0.0, 1.0])


def test_sensor_from_mission_config():
    m = SensorModel.from_mission(SensorConfig(range=12.0, fov_h=80.0, fov_v_min=-30,
                                             fov_v_max=30, mount_pitch=5.0, model="depth"))
    # mount_pitch is nose down: a forward camera's band tilts down
    assert (m.range, m.fov_h, m.fov_v_min, m.fov_v_max) == (12.0, 80.0, -35.0, 25.0)
    # a pitched 360 deg LiDAR sees lower ahead and higher behind: the union is kept
    lidar = SensorModel.from_mission(SensorConfig(fov_v_min=-7, fov_v_max=52, mount_pitch=30))
    assert (lidar.fov_v_min, lidar.fov_v_max) == (-37.0, 82.0)


def test_forest_gains_are_sane():
    f = partial_forest(size=30.0, seen_radius=6.0, seed=1)
    c, d = simple_frontiers(f.origin, f.states, f.voxel)
    vp = viewpoints_in_crop(f.origin, f.states, f.voxel, c[::5], d[::5], 0.5, (0.6, 2.4))
    start = f.flown[-1]
    cf = CostField.compute(f.origin, f.states, f.voxel, start, 0.5, coarsen=2)
    r = gain_in_crop(cf, f.origin, f.states, f.voxel, vp.positions, vp.yaws, SensorModel())
    reach = np.isfinite(r.distances)
    assert reach.mean() > 0.8
    total_unknown = np.count_nonzero(f.states == UNKNOWN)
    assert np.all(r.gains[reach] > 0) and np.all(r.gains <= total_unknown)
    assert r.gains[reach].std() > 0
