"""The emulated Mid-360: geometry of returns, FoV/range limits, timing, motion skew."""

from __future__ import annotations

import numpy as np
import pytest

from emulator.sensors import HEIGHT_OBSERVABLE_FOV_V, Lidar, LidarConfig, pose_matrix
from emulator.sensors.poses import interpolate_rays
from emulator.world import World, make_forest, make_hall
from emulator.world.geometry import CYLINDER_SEGMENTS, MeshParts, vertical_cylinders

R, CX, CY = 0.25, 5.0, 0.0
FACET = R * (1 - np.cos(np.pi / CYLINDER_SEGMENTS))  # polygon vs analytic cylinder


@pytest.fixture(scope="module")
def pole() -> World:
    """One trunk of radius 0.25 m at (5, 0), no ground."""
    trunk = vertical_cylinders([[CX, CY]], R, -5.0, 10.0)
    return World(trunk, MeshParts.empty(), ((0, -5, 0), (10, 5, 3)))


@pytest.fixture(scope="module")
def hall() -> World:
    return make_hall()


def test_returns_lie_on_the_analytic_cylinder(pole: World) -> None:
    lidar = Lidar(LidarConfig(points=50_000, noise=0.0), pole.scene)
    pts, _ = lidar.scan(pose_matrix(0.0, 0.0, 1.0))
    assert len(pts) > 50
    radial = np.hypot(pts[:, 0] - CX, pts[:, 1] - CY)
    assert np.all(radial <= R + 1e-3) and np.all(radial >= R - FACET - 1e-3)
    # the visible side faces the sensor
    assert np.all(pts[:, 0] < CX)


def test_moving_sensor_points_are_in_the_sensor_frame_at_their_own_time(pole: World) -> None:
    cfg = LidarConfig(points=50_000, noise=0.0)
    lidar = Lidar(cfg, pole.scene)
    p0 = pose_matrix(0.0, -0.5, 1.0, yaw=0.0)
    p1 = pose_matrix(0.8, 0.5, 1.3, yaw=0.6)  # fast motion and turn within one sweep
    pts, times = lidar.scan(p0, p1)
    o, dirs = interpolate_rays(p0, p1, times.astype(float) * cfg.rate, pts.astype(float))
    world = o + dirs  # dirs here are the points rotated into the world
    radial = np.hypot(world[:, 0] - CX, world[:, 1] - CY)
    assert len(pts) > 50
    assert np.abs(radial - R).max() <= FACET + 2e-3
    # the same points read as if taken from the start pose would be badly skewed
    naive = pts.astype(float) @ p0[:3, :3].T + p0[:3, 3]
    assert np.abs(np.hypot(naive[:, 0] - CX, naive[:, 1] - CY) - R).max() > 0.2


def test_range_and_vertical_fov_are_honoured(hall: World) -> None:
    cfg = LidarConfig(noise=0.0, range=8.0, min_range=0.5)
    pts, _ = Lidar(cfg, hall.scene).scan(pose_matrix(9.0, 18.0, 1.5, yaw=0.3))
    r = np.linalg.norm(pts, axis=1)
    assert len(pts) > 1000
    assert r.min() >= 0.5 and r.max() <= 8.0 + 1e-4
    el = np.degrees(np.arcsin(pts[:, 2] / r))
    assert el.min() >= -7.0 - 1e-3 and el.max() <= 52.0 + 1e-3
    assert el.min() < -5.0 and el.max() > 45.0  # the whole band is used
    az = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
    assert np.histogram(az, bins=12, range=(-180, 180))[0].min() > 0  # 360 deg around


def test_horizontal_fov_limit(hall: World) -> None:
    pts, _ = Lidar(LidarConfig(noise=0.0, fov_h=70.0), hall.scene).scan(pose_matrix(9, 18, 1.5))
    az = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
    assert len(pts) > 10_000
    assert az.min() >= -35.0 - 1e-3 and az.max() <= 35.0 + 1e-3
    assert az.min() < -34.0 and az.max() > 34.0


def test_per_axis_range_limit(hall: World) -> None:
    cfg = LidarConfig(noise=0.0, range=30.0, axis_range=(3.0, float("inf"), float("inf")))
    pts, _ = Lidar(cfg, hall.scene).scan(pose_matrix(9.0, 18.0, 1.5))
    assert np.abs(pts[:, 0]).max() <= 3.0 + 1e-5
    assert np.abs(pts[:, 1]).max() > 10.0  # y is unrestricted


def test_times_are_monotone_within_one_sweep(hall: World) -> None:
    cfg = LidarConfig(rate=10.0, dropout=0.2)
    pts, times = Lidar(cfg, hall.scene).scan(pose_matrix(9.0, 18.0, 1.5))
    assert pts.dtype == np.float32 and times.dtype == np.float32
    assert times.shape == (len(pts),)
    assert np.all(np.diff(times) >= 0)
    assert times.min() >= 0.0 and times.max() < 0.1
    assert times.max() > 0.09


def test_pattern_is_non_repetitive_and_fills_in(hall: World) -> None:
    lidar = Lidar(LidarConfig(points=2000), hall.scene)
    d0, _ = lidar.pattern(0)
    d1, _ = lidar.pattern(1)
    assert np.abs(d0 - d1).max() > 0.1
    # over 10 sweeps the directions cover the band far more densely than one sweep
    cells = set()
    counts = []
    for n in range(10):
        d, _ = lidar.pattern(n)
        az = np.floor(np.degrees(np.arctan2(d[:, 1], d[:, 0])) / 2)
        el = np.floor(np.degrees(np.arcsin(d[:, 2])) / 2)
        cells |= set(zip(az.tolist(), el.tolist(), strict=True))
        counts.append(len(cells))
    assert counts[-1] > 2.5 * counts[0]
    assert counts[-1] > 0.9 * 180 * 30  # nearly every 2 x 2 deg cell of the band


def test_dropout_and_noise(hall: World) -> None:
    pose = pose_matrix(9.0, 18.0, 1.5)
    clean, _ = Lidar(LidarConfig(noise=0.0, range=50.0), hall.scene).scan(pose)
    dropped, _ = Lidar(LidarConfig(noise=0.0, dropout=0.5, range=50.0), hall.scene).scan(pose)
    assert len(dropped) / len(clean) == pytest.approx(0.5, abs=0.03)
    noisy, _ = Lidar(LidarConfig(noise=0.05, range=50.0), hall.scene).scan(pose)
    # same pattern (sweep 0), every ray returns: compare ranges ray by ray
    assert len(noisy) == len(clean) == 20_000
    err = np.linalg.norm(noisy, axis=1) - np.linalg.norm(clean, axis=1)
    assert err.std() == pytest.approx(0.05, rel=0.1)
    assert np.all(np.isfinite(noisy))


def test_empty_world_gives_empty_finite_arrays() -> None:
    empty = World(MeshParts.empty(), MeshParts.empty(), ((0, 0, 0), (1, 1, 1)))
    pts, times = Lidar(LidarConfig(), empty.scene).scan(pose_matrix())
    assert pts.shape == (0, 3) and times.shape == (0,)


def test_bad_poses_and_configs_are_rejected(hall: World) -> None:
    lidar = Lidar(LidarConfig(), hall.scene)
    bad = pose_matrix()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="finite 4x4"):
        lidar.scan(bad)
    with pytest.raises(ValueError, match="rotation"):
        lidar.scan(np.diag([2.0, 1, 1, 1]))
    with pytest.raises(ValueError):
        LidarConfig(fov_v=(10.0, 5.0))
    with pytest.raises(ValueError):
        LidarConfig(min_range=20.0)


def test_height_observable_only_with_the_ground_in_the_fov() -> None:
    """Upright Mid-360 at 1.5 m, 10 m range: no ground. Inverted (or -52..7 in the body
    frame): most returns are ground, which pins the height."""
    w = make_forest("sparse", seed=0)
    start = w.clear_starts(1)[0]
    body = pose_matrix(start[0] + 3, start[1] + 3, 1.5)
    upright = Lidar(LidarConfig(noise=0.0), w.scene)
    pts, _ = upright.scan(upright.sensor_pose(body))
    assert np.sum(pts[:, 2] + 1.5 < 0.05) == 0
    for cfg in (LidarConfig(noise=0.0, fov_v=HEIGHT_OBSERVABLE_FOV_V),
                LidarConfig(noise=0.0, mount_roll_deg=180.0)):
        lidar = Lidar(cfg, w.scene)
        sensor = lidar.sensor_pose(body)
        pts, _ = lidar.scan(sensor)
        world = pts @ sensor[:3, :3].T + sensor[:3, 3]
        assert np.mean(np.abs(world[:, 2]) < 0.05) > 0.3


def test_no_return_rays_are_reported_beyond_range(pole: World) -> None:
    from emulator.sensors.lidar import NO_RETURN_FACTOR

    cfg = LidarConfig(points=5000, noise=0.0, no_return=True)
    pts, times = Lidar(cfg, pole.scene).scan(pose_matrix(0.0, 0.0, 1.0))
    r = np.linalg.norm(pts, axis=1)
    far = np.isclose(r, cfg.range * NO_RETURN_FACTOR, rtol=1e-5)
    assert len(pts) == 5000  # every ray reports: a hit on the pole or a no-return
    assert 0 < np.count_nonzero(~far) < 500 and np.all(r[~far] <= cfg.range)
    assert np.all(np.diff(times) >= 0) and np.all(np.isfinite(pts))


def _reference_scan(lidar: Lidar, sweep: int, p0: np.ndarray, p1: np.ndarray, rng):
    """The sweep written as plain numpy (pattern formulas of the module doc, per-ray slerp
    with scipy, sort of returns and no-return rays by fire time)."""
    from scipy.spatial.transform import Rotation, Slerp

    c = lidar.config
    j = np.arange(c.points, dtype=np.float64)
    az = np.radians(c.fov_h) * (np.mod(j / c.points + sweep * 0.6180339887498949, 1.0) - 0.5)
    u = np.mod((sweep * c.points + j) * 0.6180339887498949 + 0.5 * 0.6180339887498949, 1.0)
    s_lo, s_hi = np.sin(np.radians(c.fov_v))
    sin_el = s_lo + u * (s_hi - s_lo)
    cos_el = np.sqrt(1.0 - sin_el * sin_el)
    d = np.column_stack([cos_el * np.cos(az), cos_el * np.sin(az), sin_el])
    times = j / (c.points * c.rate)
    s = times * c.rate
    rot = Slerp([0, 1], Rotation.from_matrix([p0[:3, :3], p1[:3, :3]]))(s)
    origins = p0[:3, 3] + s[:, None] * (p1[:3, 3] - p0[:3, 3])
    rays = np.hstack([origins, rot.apply(d)]).astype(np.float32)
    r = lidar.scene.cast_rays(o3d_tensor(rays))["t_hit"].numpy().astype(np.float64)
    fired = rng.random(len(r)) >= c.dropout
    missed = fired & ~(np.isfinite(r) & (r <= c.range))
    keep = fired & ~missed
    rk = r[keep] + rng.normal(0.0, c.noise, keep.sum())
    pts = d[keep] * rk[:, None]
    ok = (rk >= c.min_range) & (rk <= c.range) & np.all(np.abs(pts) <= c.axis_range, axis=1)
    all_pts = np.vstack([pts[ok], d[missed] * (2.0 * c.range)])
    all_t = np.concatenate([times[keep][ok], times[missed]])
    order = np.argsort(all_t, kind="stable")
    return all_pts[order].astype(np.float32), all_t[order].astype(np.float32)


def o3d_tensor(a: np.ndarray):
    import open3d as o3d

    return o3d.core.Tensor(a)


def test_scan_matches_a_plain_numpy_reference(hall: World) -> None:
    """Moving, turning sensor with dropout, noise, an axis limit and no-return rays: the
    compiled pattern / interpolation / merge give the reference's points and times."""
    cfg = LidarConfig(points=4000, range=8.0, dropout=0.1, noise=0.02, no_return=True,
                      axis_range=(6.0, 6.0, 3.0), seed=9)
    lidar = Lidar(cfg, hall.scene)
    p0 = lidar.sensor_pose(pose_matrix(3.0, 4.0, 1.5, yaw=0.2))
    p1 = lidar.sensor_pose(pose_matrix(3.1, 4.05, 1.52, yaw=0.35))
    lidar.sweeps = 5
    pts, times = lidar.scan(p0, p1)
    ref_pts, ref_t = _reference_scan(lidar, 5, p0, p1, np.random.default_rng([cfg.seed, 4]))
    assert len(pts) == len(ref_pts) and len(pts) > 1000
    assert np.array_equal(times, ref_t)
    np.testing.assert_allclose(pts, ref_pts, atol=1e-5)
    assert np.any(np.linalg.norm(pts, axis=1) > cfg.range)  # no-return rays are in
