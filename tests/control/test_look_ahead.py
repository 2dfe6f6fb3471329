"""FAME with a depth camera: the yaw looks along the path, the drone flies only into space it
has seen (fp_flight/control/look_ahead.py), the camera's no-return pixels carve free space.

Real parts: the emulator's depth camera casting rays into a mesh, the onboard VoxelMap
carving them, the trajectory and the guard on that map.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from emulator.sensors import DepthCamera, DepthConfig, pose_matrix
from emulator.world import World
from emulator.world.geometry import MeshParts, boxes
from fp_flight.control.look_ahead import STOP_MARGIN_M, guard_stop, unseen_ahead
from fp_flight.control.paths import DenseCrop
from fp_flight.control.search import FREE, OCCUPIED, UNKNOWN
from fp_flight.control.setpoint import wrap_deg
from fp_flight.control.trajectory import Trajectory
from fp_flight.mission import LimitsConfig, Mission, load_mission
from fp_flight.perception import VoxelMap

LIM = LimitsConfig()  # 1 m/s, 1 m/s^2, 45 deg/s
VOXEL = 0.2


def yaws(tr: Trajectory, dt_s: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(tr.t0_ns, tr.end_ns + 10**9, int(dt_s * 1e9))
    return t, np.array([tr.sample(int(x)).yaw_deg for x in t])


def test_yaw_looks_along_the_path_then_turns_to_the_viewpoint() -> None:
    # east 6 m, then north 4 m; the drone faces north, the viewpoint looks south
    path = np.array([[0.0, 0.0, 1.2], [6.0, 0.0, 1.2], [6.0, 4.0, 1.2]])
    tr = Trajectory.along(path, 0, LIM, start_yaw_deg=90.0, end_yaw_deg=-90.0,
                          look_ahead_s=2.0)
    t, y = yaws(tr)
    rate = np.abs([wrap_deg(b - a) for a, b in zip(y[:-1], y[1:], strict=True)]) / 0.01
    assert rate.max() <= LIM.yaw_rate_max * (1 + 1e-6)
    p = np.array([tr.sample(int(x)).position for x in t])
    on_leg1 = (p[:, 0] > 2.0) & (p[:, 0] < 3.5)  # looking 2 s (2 m) ahead: east
    assert on_leg1.any() and np.all(np.abs(y[on_leg1]) < 5.0)
    on_leg2 = (p[:, 1] > 1.0) & (p[:, 1] < 1.5)
    assert on_leg2.any() and np.all(np.abs(y[on_leg2] - 90.0) < 5.0)  # north along leg 2
    assert abs(wrap_deg(tr.sample(tr.end_ns).yaw_deg + 90.0)) < 1e-6  # the viewpoint's yaw
    assert tr.done(tr.end_ns) and not tr.done(tr.end_ns - 10**8)


def test_default_yaw_turns_at_once_as_before() -> None:
    path = np.array([[0.0, 0.0, 1.2], [6.0, 0.0, 1.2]])
    tr = Trajectory.along(path, 0, LIM, start_yaw_deg=180.0, end_yaw_deg=-90.0)
    assert tr.sample(10**9).yaw_deg == pytest.approx(180.0 + 45.0 - 360.0)  # -135: 1 s in
    assert tr.sample(2 * 10**9).yaw_deg == pytest.approx(-90.0)


def corridor() -> DenseCrop:
    """Seen free space for x in [0, 3) m (y, z +-1 m about y = 0, z = 1.2), unknown beyond."""
    states = np.full((40, 10, 10), FREE, np.int8)  # x 0..8, y -1..1, z 0.2..2.2
    states[15:] = UNKNOWN
    return DenseCrop(np.array([0.0, -1.0, 0.2]), states, VOXEL)


def test_unseen_ahead_finds_where_the_tube_leaves_seen_space() -> None:
    crop = corridor()
    path = np.array([[0.5, 0.0, 1.2], [7.0, 0.0, 1.2]])
    at = unseen_ahead(crop, path, horizon=6.0, radius=0.25, clearance=0.45, ignore=0.45)
    assert at is not None and 3.0 - 0.5 - 0.25 - VOXEL <= at <= 3.0 - 0.5
    assert unseen_ahead(crop, path, horizon=1.5, radius=0.25, clearance=0.45,
                        ignore=0.45) is None  # beyond the horizon: not yet
    states = crop.states.copy()
    states[8, 5, 5] = OCCUPIED  # a trunk on the way, at x = 1.7 m
    at = unseen_ahead(DenseCrop(crop.origin, states, VOXEL), path, 6.0, 0.25, 0.45, 0.45)
    assert at is not None and at < 1.7 - 0.5 - 0.3


def test_guard_stops_short_of_unseen_space_facing_it() -> None:
    crop = corridor()
    path = np.array([[1.5, 0.0, 1.2], [2.5, 0.0, 1.2], [2.5, 0.0, 1.2], [7.0, 0.0, 1.2]])
    v = np.array([1.0, 0.0, 0.0])
    cut = guard_stop(crop, path, path[0], v, a_max=1.0, radius=0.25, clearance=0.45)
    assert cut is not None
    stop, yaw = cut
    stop_x = stop[-1, 0]
    unseen_x = 3.0 + VOXEL / 2  # the first unknown voxel's centre
    assert 1.5 + 0.5 - 1e-9 <= stop_x <= unseen_x - 0.25 - STOP_MARGIN_M + 1e-9  # in time
    assert yaw == pytest.approx(0.0)  # looks at the unseen space
    assert guard_stop(crop, path[:2], path[0], v, 1.0, 0.25, 0.45) is None  # ends in seen


def test_depth_camera_no_return_pixels_carve_what_the_guard_needs() -> None:
    """A trunk 3 m ahead, nothing else within the camera's 4.5 m: without no-return pixels
    the open space beside and above it stays unknown; with them the way ahead is seen, the
    way behind is not."""
    world = World(boxes([[3.0, -0.1, 0.0]], [[3.2, 0.1, 3.0]]), MeshParts.empty(),
                  ((-5, -5, 0), (8, 5, 3)))
    pose = pose_matrix(0.0, 0.0, 1.2)
    lo, hi = np.array([-5.0, -5.0, 0.0]), np.array([8.0, 5.0, 3.0])
    known = {}
    for no_return in (False, True):
        cam = DepthCamera(DepthConfig(width=80, height=60, noise=0.0, range=4.5,
                                      no_return=no_return), world.scene)
        pts, _ = cam.scan(pose)
        assert np.all(pts[:, 0] <= 4.5 + 1e-4)  # depth within range, whatever the pixel
        if no_return:  # every pixel, the misses at depth = range (beyond it in distance)
            missed = np.abs(pts[:, 0] - 4.5) < 1e-4
            assert len(pts) == 80 * 60 and missed.sum() > 1000
            assert np.all(np.linalg.norm(pts[missed], axis=1) > 4.5)
        vmap = VoxelMap(voxel=VOXEL, bounds=(lo, hi))
        world_pts = pts @ pose[:3, :3].T + pose[:3, 3]
        vmap.integrate(pose[:3, 3], world_pts, 4.5)
        known[no_return] = vmap
    ahead = np.array([[0.0, 0.0, 1.2], [2.0, 0.6, 1.2]])  # beside the trunk, in view
    aside = np.array([[0.0, 0.0, 1.2], [1.0, 1.5, 1.2]])  # 56 deg off the optical axis
    behind = np.array([[0.0, 0.0, 1.2], [-2.0, 0.0, 1.2]])
    assert unseen_ahead(known[False], ahead, 3.0, 0.25, 0.45, 0.45) is not None
    assert unseen_ahead(known[True], ahead, 3.0, 0.25, 0.45, 0.45) is None
    assert unseen_ahead(known[True], aside, 3.0, 0.25, 0.45, 0.45) is not None
    assert unseen_ahead(known[True], behind, 3.0, 0.25, 0.45, 0.45) is not None


def test_depth_missions_plan_optimistically_and_look_along_the_path() -> None:
    fame = load_mission("missions/paper/sparse_n1_fame_std.toml")
    assert fame.limits.fly_unknown and fame.limits.yaw_mode == "path"
    assert fame.sensor.no_return
    lidar = load_mission("missions/paper/sparse_n1_froshe_std.toml")
    assert not lidar.limits.fly_unknown and lidar.limits.yaw_mode == "target"
    told = Mission.model_validate({"sensor": {"model": "depth", "fov_h": 80.0,
                                              "fov_v_min": -30.0, "fov_v_max": 30.0},
                                   "limits": {"fly_unknown": False}})
    assert not told.limits.fly_unknown and told.limits.yaw_mode == "path"
    assert math.isclose(told.limits.v_max, 1.0)
