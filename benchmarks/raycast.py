"""Benchmark: emulated LiDAR ray casting, world build and ground-truth build.

    .venv/bin/python benchmarks/raycast.py [--scans 50] [--threads 1] [--mounts]

Reports medians (the machine is shared; medians resist the noise): per 20,000-point
Mid-360 sweep in the 50 m sparse and dense forests, the whole ``Lidar.scan`` (pattern,
per-point pose interpolation, one batched ``cast_rays``, noise, filtering) and the
``cast_rays`` call alone; the depth camera at 160x120 and 640x480; the world build
and the 0.2 m ground-truth build. Open3D's casting runs on ``--threads`` threads
(``nthreads`` of ``cast_rays``; the ground truth uses Open3D's default thread count).

``--mounts`` adds the evidence for the sensor-mount advice: for an upright Mid-360
(-7..52 deg), an inverted one (-52..7 deg in the body frame), and one pitched 20 or
30 deg down, the returns per scan, the voxels of the 0.5-2.5 m band that one second of
scans sweeps through (free space carved, median of 10 spots), and the odometry error
(fp_flight's KISS-ICP ``LidarOdometry``) after 30 m flown at 1 m/s and 1.5 m with a
gentle altitude and yaw weave, in the sparse and dense forests.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import open3d as o3d

from emulator.sensors import DepthCamera, DepthConfig, Lidar, LidarConfig, pose_matrix
from emulator.world import make_forest


def _median_ms(fn, n: int) -> float:
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return 1000.0 * statistics.median(out)


def _free_poses(world, n: int) -> list[np.ndarray]:
    """Poses along y = 25 at 1.5 m, 0.1 m apart (1 m/s at 10 Hz), clear of trunks."""
    poses = []
    x = 5.0
    while len(poses) < n + 1:
        p = np.array([x, 25.0, 1.5])
        if not world.collides(p, 0.3):
            poses.append(pose_matrix(*p, yaw=0.05 * len(poses)))
        x += 0.1
    return poses


MOUNTS = {
    "upright -7..52": LidarConfig(),
    "inverted -52..7": LidarConfig(fov_v=(-52.0, 7.0)),
    "pitched 20 down": LidarConfig(mount_pitch_deg=20.0),
    "pitched 30 down": LidarConfig(mount_pitch_deg=30.0),
}


def _band_voxels(world, cfg: LidarConfig, spots: list[np.ndarray]) -> float:
    """Median over ``spots`` of the 0.2 m voxels in z 0.5..2.5 that the rays of ten
    sweeps (turning 0.3 rad per sweep) pass through before their hit or max range."""
    lidar = Lidar(cfg, world.scene)
    steps = np.arange(0.0, cfg.range, 0.1)
    counts = []
    for p in spots:
        seen: set[tuple[int, int, int]] = set()
        for k in range(10):
            sensor = lidar.sensor_pose(pose_matrix(*p, yaw=0.3 * k))
            d, _ = lidar.pattern(k)
            dw = d @ sensor[:3, :3].T
            rays = np.hstack([np.broadcast_to(sensor[:3, 3], dw.shape), dw]).astype(np.float32)
            hit = world.scene.cast_rays(o3d.core.Tensor(rays), nthreads=1)["t_hit"].numpy()
            along = steps[None, :] <= np.minimum(hit, cfg.range)[:, None]
            q = (sensor[:3, 3][None, None] + dw[:, None, :] * steps[None, :, None])[along]
            q = q[(q[:, 2] >= 0.5) & (q[:, 2] < 2.5)]
            seen |= set(map(tuple, np.floor(q / 0.2).astype(int).tolist()))
        counts.append(len(seen))
    return float(np.median(counts))


def _drift(world, cfg: LidarConfig, dist: float = 30.0) -> tuple[int, float, np.ndarray]:
    """Fly ``dist`` m along +x at 1 m/s through the most open lane; (returns per scan,
    median odometry ms, final position error (3,) m)."""
    from fp_flight.perception.odometry import LidarOdometry, OdometryConfig
    from fp_flight.perception.scan import Scan

    t = world.trunks
    sel = (t[:, 0] > 3.0) & (t[:, 0] < 7.0 + dist)
    lanes = np.arange(10.0, 40.0, 0.1)
    y = lanes[np.argmax([(np.abs(t[sel, 1] - v) - t[sel, 2]).min() for v in lanes])]

    def body(i: float) -> np.ndarray:
        s = i / cfg.rate
        return pose_matrix(5.0 + s, y, 1.5 + 0.2 * np.sin(0.3 * s), yaw=0.1 * np.sin(0.5 * s))

    lidar = Lidar(cfg, world.scene)
    mount = lidar.body_from_sensor
    odo = LidarOdometry(OdometryConfig(), body(0.5) @ mount)
    n = int(dist * cfg.rate)
    ms, returns = [], []
    for i in range(n):
        pts, times = lidar.scan(body(i) @ mount, body(i + 1) @ mount)
        res = odo.register(Scan(i * 100_000_000, pts, times))
        ms.append(res.ms)
        returns.append(len(pts))
    err = res.pose_world[:3, 3] - (body(n - 0.5) @ mount)[:3, 3]
    return int(np.median(returns)), float(np.median(ms)), err


def mounts_report() -> None:
    for density in ("sparse", "dense"):
        world = make_forest(density, seed=0)
        rng = np.random.default_rng(0)
        spots: list[np.ndarray] = []
        while len(spots) < 10:
            p = np.array([rng.uniform(10, 40), rng.uniform(10, 40), 1.5])
            if not world.collides(p, 0.5):
                spots.append(p)
        for name, cfg in MOUNTS.items():
            band = _band_voxels(world, cfg, spots)
            returns, ms, err = _drift(world, cfg)
            print(
                f"{density:6s} {name:16s} returns/scan {returns:6d}  band voxels/s {band:7.0f}"
                f"  odometry {ms:5.1f} ms  error after 30 m x/y/z {err[0]:+.2f} {err[1]:+.2f}"
                f" {err[2]:+.2f} m ({100 * np.linalg.norm(err) / 30.0:.2f} %)",
                flush=True,
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=50)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--mounts", action="store_true", help="also compare sensor mounts")
    args = ap.parse_args()
    print(f"open3d {o3d.__version__}, cast_rays nthreads={args.threads}, {args.scans} scans")
    for density in ("sparse", "dense"):
        t = time.perf_counter()
        world = make_forest(density, seed=0)
        build = time.perf_counter() - t
        t = time.perf_counter()
        truth = world.ground_truth(0.2)
        gt = time.perf_counter() - t
        lidar = Lidar(LidarConfig(threads=args.threads), world.scene)
        poses = _free_poses(world, args.scans)
        k = iter(range(10**9))

        def one_scan(lidar=lidar, poses=poses, k=k) -> None:
            i = next(k) % args.scans
            lidar.scan(poses[i], poses[i + 1])

        scan_ms = _median_ms(one_scan, args.scans)
        pts, _ = lidar.scan(poses[0], poses[1])
        d, times = lidar.pattern(0)
        rays = o3d.core.Tensor(
            np.hstack([np.broadcast_to(poses[0][:3, 3], d.shape), d @ poses[0][:3, :3].T])
            .astype(np.float32)
        )
        cast_ms = _median_ms(lambda w=world, r=rays: w.scene.cast_rays(r, nthreads=args.threads),
                             args.scans)
        print(
            f"{density:6s} forest: {len(world.trunks)} trunks, {world.triangle_count} triangles; "
            f"build {1000 * build:.0f} ms; ground truth 0.2 m {gt:.2f} s "
            f"({truth.grid.size} voxels); Lidar.scan 20k rays {scan_ms:.2f} ms median "
            f"(cast_rays alone {cast_ms:.2f} ms; {len(pts)} returns)"
        )
        for w_px, h_px in ((160, 120), (640, 480)):
            cam = DepthCamera(DepthConfig(width=w_px, height=h_px, threads=args.threads),
                              world.scene)
            ms = _median_ms(lambda c=cam, p=poses[0]: c.scan(p), max(5, args.scans // 5))
            print(f"{'':6s}   depth camera {w_px}x{h_px}: {ms:.2f} ms median")
    if args.mounts:
        mounts_report()


if __name__ == "__main__":
    main()
