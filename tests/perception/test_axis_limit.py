"""The exploration map's box (``map.axis_range``) and why the hall needs the full range.

The crafted case of the hall crashes (issue 13): KISS-ICP given only 10 m of a
minimal-feature hall sees no end wall mid-hall and drifts along it (the drones flew into a
wall and a crate on that estimate: 4.5 m off by 54 s in ``missions/hall.toml``, 2 drones,
FAME-like + FP, seed 0); given the Mid-360's 40 m it holds. The map keeps the
paper's 10 m in x through the box, not through the sensor.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from emulator.sensors.lidar import Lidar, LidarConfig
from emulator.world import make_hall
from fp_flight.geometry import body_pose_from_sensor, sensor_pose_from_body
from fp_flight.mission import load_mission
from fp_flight.perception import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    LidarOdometry,
    OdometryConfig,
    Scan,
    VoxelMap,
)
from fp_flight.perception.axis_limit import ray_limits

ROOT = Path(__file__).resolve().parents[2]


def test_rays_are_cut_where_they_leave_the_box() -> None:
    o = np.array([1.0, 9.0, 1.0])
    pts = np.array([[25.0, 9.0, 1.0], [1.0, 17.0, 1.0], [8.0, 9.0, 1.0], [21.0, 29.0, 1.0],
                    [1.0, 9.0, 1.0], [np.nan, 0.0, 0.0]])
    lim = ray_limits(o, pts, (10.0, 40.0, 40.0))
    assert lim[:3] == pytest.approx([10.0, 8.0, 7.0])
    assert lim[3] == pytest.approx(10.0 * np.sqrt(2.0))  # leaves through x = 11 on the diagonal
    assert lim[4] == 0.0 and np.isnan(lim[5])
    assert ray_limits(o, pts, None) is None


def test_the_map_takes_a_scan_only_inside_the_box() -> None:
    m = VoxelMap(0.2, (np.zeros(3), np.array([36.0, 18.0, 3.0])))
    o = np.array([1.0, 9.0, 1.0])
    pts = np.array([[25.0, 9.0, 1.0], [1.0, 17.0, 1.0], [8.0, 9.0, 1.0]])
    m.integrate(o, pts, 40.0, ray_limits(o, pts, (10.0, 40.0, 40.0)))
    got = m.query(np.array([[10.9, 9, 1], [11.3, 9, 1], [24.9, 9, 1],
                            [1, 16.9, 1], [1, 17.05, 1], [8.1, 9, 1]]))
    # the 24 m ray: free to x = 11, nothing beyond, no hit; the others end in hits
    assert got.tolist() == [FREE, UNKNOWN, UNKNOWN, FREE, OCCUPIED, OCCUPIED]


def _drift_along_the_hall(max_range: float, seconds: float) -> float:
    """|error| (m) of KISS-ICP after flying 1 m/s along the middle of the turned hall."""
    mission = load_mission(ROOT / "missions" / "hall_pair.toml")
    w = make_hall(seed=0, long_axis=mission.world.hall_axis)
    lidar = Lidar(LidarConfig(points=mission.sensor.points, range=max_range, threads=1,
                              no_return=True, mount_pitch_deg=mission.sensor.mount_pitch),
                  w.scene)

    def body(t: float) -> np.ndarray:  # from rest at 1 m/s^2 to 1 m/s, along x, mid-width
        T = np.eye(4)
        T[:3, 3] = (6.0 + (0.5 * t * t if t < 1.0 else t - 0.5), 9.0, 1.2)
        return T

    bs = lidar.body_from_sensor
    cfg = dataclasses.replace(OdometryConfig.of_mission(mission), max_range=max_range)
    odo = LidarOdometry(cfg, sensor_pose_from_body(body(0.05), bs))
    for k in range(int(seconds / 0.1)):
        t = k * 0.1
        pts, times = lidar.scan(lidar.sensor_pose(body(t)), lidar.sensor_pose(body(t + 0.1)))
        res = odo.register(Scan(int(t * 1e9), pts, times))
    est = body_pose_from_sensor(res.pose_world, bs)[:3, 3]
    return float(np.linalg.norm(est - body(t + 0.05)[:3, 3]))


def test_hall_odometry_needs_the_full_range() -> None:
    mission = load_mission(ROOT / "missions" / "hall_pair.toml")
    assert mission.sensor.range >= 30 and mission.map.axis_range[0] == 10.0
    # measured (the mission's KISS-ICP settings): 0.04-0.10 m with 40 m; 10 m drifts 1.9 m
    # in 8 s, 5.7 m in 12 s
    assert _drift_along_the_hall(mission.sensor.range, 8.0) < 0.3
    assert _drift_along_the_hall(10.0, 8.0) > 1.0  # the crashes' cause
