"""A scripted flight through a small emulated forest: KISS-ICP odometry + voxel map +
frontiers, checked against the world's ground truth; and divergence handling."""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from emulator.sensors.lidar import HEIGHT_OBSERVABLE_FOV_V, Lidar, LidarConfig
from emulator.sensors.poses import pose_matrix
from emulator.world import make_forest
from fp_flight.geometry import body_pose_from_sensor, sensor_pose_from_body
from fp_flight.perception import (
    OCCUPIED,
    UNKNOWN,
    FrontierTracker,
    LidarOdometry,
    OdometryConfig,
    Scan,
    VoxelMap,
)

V = 0.2
PERIOD = 0.1


def body_path(start, t):
    """Body pose at t s: 1 m/s along +x, a gentle 1.5 m sine in y, yaw along the path."""
    x = start[0] + t
    y = start[1] + 1.5 * np.sin(0.2 * t)
    yaw = np.arctan2(0.3 * np.cos(0.2 * t), 1.0)
    return pose_matrix(x, y, 1.5, yaw=yaw)


def clear_start(w, seconds=10.0):
    """Start (x, y) whose whole :func:`body_path` stays 0.5 m clear of trunks."""
    ts = np.arange(0.0, seconds + PERIOD, 0.05)
    for y0 in np.arange(2.0, 18.0, 0.25):
        start = np.array([1.0, y0])
        pts = np.array([body_path(start, t)[:3, 3] for t in ts])
        if not np.any(w.collides(pts, 0.5)):
            return start
    raise AssertionError("no clear path in this forest")


def occupancy_scores(m, truth, lo, hi):
    """(precision, recall) of OCCUPIED voxels with a one-voxel tolerance: a map-occupied
    voxel in bounds is right if a truly occupied voxel is within one voxel (26-neighbours);
    recall is over the truly occupied voxels the map has observed (not UNKNOWN)."""
    occ = m.occupied_centers(lo, hi)
    t_occ = truth.occupied_centers()
    r = np.sqrt(3) * V + 1e-6
    precision = float(np.mean(np.isfinite(cKDTree(t_occ).query(occ, distance_upper_bound=r)[0])))
    seen = t_occ[m.query(t_occ) != UNKNOWN]
    found = np.isfinite(cKDTree(occ).query(seen, distance_upper_bound=r)[0])
    return precision, float(np.mean(found)), len(seen)


@pytest.fixture(scope="module")
def flight():
    w = make_forest("sparse", size=(20.0, 20.0), seed=0)
    lo, hi = w.lo, w.hi
    truth = w.ground_truth(V)
    start = clear_start(w)
    lidar = Lidar(LidarConfig(points=20_000, fov_v=HEIGHT_OBSERVABLE_FOV_V), w.scene)
    bs = lidar.body_from_sensor
    odo = LidarOdometry(OdometryConfig(), sensor_pose_from_body(body_path(start, PERIOD / 2), bs))
    m = VoxelMap(V, (lo, hi))
    ft = FrontierTracker(m, (lo, hi))
    results, coverage, frontier_counts = [], [], []
    for k in range(100):
        t = k * PERIOD
        pts, times = lidar.scan(
            lidar.sensor_pose(body_path(start, t)), lidar.sensor_pose(body_path(start, t + PERIOD))
        )
        res = odo.register(Scan(int(t * 1e9), pts, times))
        results.append(res)
        if res.ok:
            m.integrate(res.origin_world, res.points_world, 10.0)
            frontier_counts.append(len(ft.update().positions))
        if k % 20 == 19:
            coverage.append(truth.coverage(m.known_centers(lo, hi)))
    truth_end = body_path(start, 99 * PERIOD + PERIOD / 2)
    return dict(
        w=w,
        m=m,
        ft=ft,
        truth=truth,
        results=results,
        coverage=coverage,
        bs=bs,
        truth_end=truth_end,
        frontier_counts=frontier_counts,
        start=start,
    )


def test_odometry_drift_is_small(flight):
    res = flight["results"]
    assert all(r.ok for r in res), [r.reason for r in res if not r.ok]
    body_end = body_pose_from_sensor(res[-1].pose_world, flight["bs"])
    gt = flight["truth_end"]
    path = np.array([body_path(flight["start"], k * PERIOD)[:3, 3] for k in range(100)])
    dist = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    err = np.linalg.norm(body_end[:3, 3] - gt[:3, 3])
    assert dist > 9.5
    assert err < 0.02 * dist, f"drift {err:.3f} m over {dist:.1f} m"
    assert abs(body_end[2, 3] - gt[2, 3]) < 0.1  # height stays observable
    dyaw = Rotation.from_matrix(gt[:3, :3].T @ body_end[:3, :3]).magnitude()
    assert np.degrees(dyaw) < 2.0
    assert res[-1].stamp_ns == int(99 * PERIOD * 1e9 + PERIOD / 2 * 1e9)


def test_map_matches_ground_truth(flight):
    w, m = flight["w"], flight["m"]
    precision, recall, n_seen = occupancy_scores(m, flight["truth"], w.lo, w.hi)
    assert n_seen > 300
    assert precision >= 0.85, precision
    assert recall >= 0.85, recall


def test_coverage_grows_and_frontiers_exist(flight):
    cov = flight["coverage"]
    assert all(b > a for a, b in zip(cov, cov[1:], strict=False)), cov
    assert cov[0] > 0.02 and cov[-1] > 1.5 * cov[0]
    f = flight["ft"].frontiers
    lo, hi = flight["w"].lo, flight["w"].hi
    assert len(f) > 100 and np.all(f >= lo) and np.all(f <= hi)
    assert np.all(flight["m"].query(f) != OCCUPIED)


def test_divergence_and_bad_scans_are_rejected_not_mapped():
    w = make_forest("sparse", size=(20.0, 20.0), seed=1)
    start = clear_start(w, 2.0)
    lidar = Lidar(LidarConfig(points=20_000, fov_v=HEIGHT_OBSERVABLE_FOV_V), w.scene)
    odo = LidarOdometry(OdometryConfig(), lidar.sensor_pose(body_path(start, PERIOD / 2)))
    out = []
    for k in range(16):
        t = k * PERIOD
        p0, p1 = (
            lidar.sensor_pose(body_path(start, t)),
            lidar.sensor_pose(body_path(start, t + PERIOD)),
        )
        pts, times = lidar.scan(p0, p1)
        if k == 8:  # scan taken 2.5 m aside and turned 60 deg: no plausible registration
            q = p0.copy()
            q[:3, 3] += [0.0, 2.5, 0.0]
            q[:3, :3] = Rotation.from_euler("z", 60, degrees=True).as_matrix() @ p0[:3, :3]
            pts, times = lidar.scan(q, q)
        if k == 10:
            pts, times = pts[:50], times[:50]  # nearly empty
        if k == 11:
            pts = np.full_like(pts, np.nan)
        out.append(odo.register(Scan(int(t * 1e9), pts, times)))
    bad = [k for k, r in enumerate(out) if not r.ok]
    assert bad == [8, 10, 11], [(k, r.reason) for k, r in enumerate(out)]
    assert "too few" in out[10].reason and out[11].counts.nonfinite > 1000
    assert all(len(out[k].points_world) == 0 for k in bad)
    assert odo.n_rejected == 3
    gt = lidar.sensor_pose(body_path(start, 15 * PERIOD + PERIOD / 2))
    assert np.linalg.norm(out[-1].pose_world[:3, 3] - gt[:3, 3]) < 0.1  # recovered
    with pytest.raises(ValueError):
        LidarOdometry(OdometryConfig(), np.full((4, 4), np.nan))


def test_pitched_mount_keeps_height_through_the_extrinsic():
    """A Mid-360 in its default FoV (-7..52 deg) pitched 30 deg nose down sees the ground;
    odometry runs in the sensor frame and body poses come back through the extrinsic."""
    w = make_forest("sparse", size=(20.0, 20.0), seed=0)
    start = clear_start(w, 6.0)
    lidar = Lidar(LidarConfig(points=20_000, mount_pitch_deg=30.0), w.scene)
    bs = lidar.body_from_sensor
    assert not np.allclose(bs, np.eye(4))
    odo = LidarOdometry(OdometryConfig(), sensor_pose_from_body(body_path(start, PERIOD / 2), bs))
    for k in range(60):
        t = k * PERIOD
        pts, times = lidar.scan(
            lidar.sensor_pose(body_path(start, t)), lidar.sensor_pose(body_path(start, t + PERIOD))
        )
        res = odo.register(Scan(int(t * 1e9), pts, times))
        assert res.ok, res.reason
    body = body_pose_from_sensor(res.pose_world, bs)
    gt = body_path(start, 59 * PERIOD + PERIOD / 2)
    assert np.linalg.norm(body[:3, 3] - gt[:3, 3]) < 0.1
    assert abs(body[2, 3] - gt[2, 3]) < 0.05
    assert np.allclose(body[:3, :3], gt[:3, :3], atol=0.03)  # level body, not the sensor tilt
