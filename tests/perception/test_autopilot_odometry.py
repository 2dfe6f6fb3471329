"""Scans placed with the autopilot's poses (``map.odometry = "autopilot"``): points land on
the true surfaces, sweeps are deskewed, and missing or stale poses reject the scan."""

import numpy as np
import open3d as o3d

from emulator.sensors.lidar import Lidar, LidarConfig
from emulator.world import make_forest
from fp_flight.geometry import yaw_of
from fp_flight.perception import OdometryConfig, Scan, VoxelMap
from fp_flight.perception.autopilot_odometry import AutopilotOdometry, pose_history
from tests.perception.test_flight import PERIOD, V, body_path, clear_start, occupancy_scores


def _fly(seconds=5.0, history_rate=50.0):
    w = make_forest("sparse", size=(20.0, 20.0), seed=0)
    start = clear_start(w)
    lidar = Lidar(LidarConfig(points=10_000, noise=0.0), w.scene)
    history = pose_history()
    odo = AutopilotOdometry(OdometryConfig(), lidar.body_from_sensor, history)
    m = VoxelMap(V, (w.lo, w.hi))
    results = []
    dt = 1.0 / history_rate
    t_hist = 0.0
    for k in range(int(seconds / PERIOD)):
        t = k * PERIOD
        while t_hist <= t + PERIOD + 1e-9:  # telemetry up to the end of the sweep
            b = body_path(start, t_hist)
            history.add(int(round(t_hist * 1e9)), b[:3, 3], yaw_of(b))
            t_hist += dt
        pts, times = lidar.scan(lidar.sensor_pose(body_path(start, t)),
                                lidar.sensor_pose(body_path(start, t + PERIOD)))
        res = odo.register(Scan(int(round(t * 1e9)), pts, times))
        results.append((res, len(pts)))
        if res.ok:
            m.integrate(res.origin_world, res.points_world, 10.0)
    return w, m, results, start


def test_points_land_on_true_surfaces_and_the_map_is_exact():
    w, m, results, start = _fly()
    assert all(r.ok for r, _ in results), [r.reason for r, _ in results if not r.ok]
    res, n = results[-1]
    in_range = res.points_world[: res.n_points]
    d = w.scene.compute_distance(o3d.core.Tensor(in_range.astype(np.float32))).numpy()
    assert np.median(d) < 0.01 and np.quantile(d, 0.95) < 0.03  # deskewed, no drift
    mid = body_path(start, (len(results) - 1) * PERIOD + PERIOD / 2)
    assert np.linalg.norm(res.origin_world - mid[:3, 3]) < 1e-3
    precision, recall, n_seen = occupancy_scores(m, w.ground_truth(V), w.lo, w.hi)
    assert n_seen > 200 and precision > 0.95 and recall > 0.95


def test_missing_or_stale_poses_reject_the_scan():
    history = pose_history()
    odo = AutopilotOdometry(OdometryConfig(), np.eye(4), history)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-5, 5, (1000, 3))
    times = np.linspace(0, PERIOD, 1000)
    res = odo.register(Scan(0, pts, times))
    assert not res.ok and res.reason == "no autopilot pose yet"
    history.add(0, np.zeros(3), 0.0)
    history.add(int(0.5e9), np.array([0.5, 0.0, 0.0]), 0.0)
    res = odo.register(Scan(int(1e9), pts, times))  # 0.6 s past the newest pose
    assert not res.ok and res.reason == "autopilot pose too old"
    res = odo.register(Scan(int(0.1e9), pts, times))
    assert res.ok and abs(res.origin_world[0] - 0.15) < 1e-9  # interpolated at mid-sweep
    pts[::10] = np.nan
    res = odo.register(Scan(int(0.2e9), pts, times))
    assert res.ok and res.counts.nonfinite == 100 and np.all(np.isfinite(res.points_world))
    history.add(int(0.6e9), np.array([np.nan, 0, 0]), 0.0)  # ignored, not stored
    history.add(int(0.4e9), np.zeros(3), 0.0)  # out of order: ignored
    assert len(history) == 2
    assert odo.n_rejected == 2 and odo.n_registered == 2
