"""KISS-ICP settings in the paper's hall: CPU per scan and drift, side by side.

The hall_pair mission (issue 13) spends about two thirds of its lockstep time in KISS-ICP's
registration (py-spy, 20 sim s, unloaded: ``Registration.align_points_to_map`` 66 % of all
samples): 40 m of a minimal-feature hall gives ~20k-point scans of walls, floor and
ceiling. This flies one scripted path through the turned hall (from rest at 1 m/s^2 to
1 m/s along the hall, a sideways leg, a yaw turn and back, ``--seconds`` long, the body
tilted by its acceleration as the emulator's multirotor) and registers the same scans
with each candidate configuration, one core.

Columns: median, p95 and max thread-CPU ms per scan (KISS-ICP calls plus our filter and fit check),
source points registered per scan (median), the largest and the final position error
against the true path (m), scans rejected.

Usage: ``.venv/bin/python benchmarks/odometry_hall.py [--seconds 40] [--configs a,b]``
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from emulator.sensors.lidar import Lidar, LidarConfig  # noqa: E402
from emulator.world import make_hall  # noqa: E402
from fp_flight.geometry import body_pose_from_sensor, sensor_pose_from_body  # noqa: E402
from fp_flight.mission import load_mission  # noqa: E402
from fp_flight.perception import LidarOdometry, OdometryConfig, Scan  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
G = 9.81


def _waypoints() -> np.ndarray:
    """The route (x, y, z m, yaw rad) in the turned hall: along it, sideways, back."""
    return np.array([[4.0, 9.0, 1.2, 0.0], [26.0, 9.0, 1.2, 0.0], [26.0, 14.0, 1.6, 1.57],
                     [9.0, 14.0, 1.0, 3.14], [9.0, 5.0, 1.4, 4.71]])


def body_path(t: np.ndarray) -> np.ndarray:
    """(T, 4, 4) world-from-body at times ``t`` s: the route at 1 m/s, trapezoidal at
    1 m/s^2 per leg, yaw turning to the next waypoint's over a leg's first 2 s,
    roll/pitch = atan(a / g) of the acceleration."""
    wp = _waypoints()
    legs = np.linalg.norm(np.diff(wp[:, :3], axis=0), axis=1)
    dur = legs + 1.0  # 1 m/s cruise, 1 s of accelerating and braking in all
    starts = np.concatenate([[0.0], np.cumsum(dur)])
    out = np.zeros((len(t), 4, 4))
    for k, tk in enumerate(t):
        i = min(int(np.searchsorted(starts, tk, side="right")) - 1, len(legs) - 1)
        s_t = min(tk - starts[i], dur[i])
        length = legs[i]
        if s_t < 1.0:
            s, a = 0.5 * s_t**2, 1.0
        elif s_t > dur[i] - 1.0:
            r = dur[i] - s_t
            s, a = length - 0.5 * r**2, -1.0
        else:
            s, a = s_t - 0.5, 0.0
        d = (wp[i + 1, :3] - wp[i, :3]) / length
        p = wp[i, :3] + s * d
        yaw = wp[i, 3] + (wp[i + 1, 3] - wp[i, 3]) * min(1.0, s_t / 2.0)  # <= 0.8 rad/s
        acc_body = a * np.array([d[0] * math.cos(yaw) + d[1] * math.sin(yaw),
                                 -d[0] * math.sin(yaw) + d[1] * math.cos(yaw)])
        pitch, roll = math.atan(acc_body[0] / G), -math.atan(acc_body[1] / G)
        cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
        cr, sr = math.cos(roll), math.sin(roll)
        R = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array(
            [[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]) @ np.array([[1, 0, 0], [0, cr, -sr],
                                                                [0, sr, cr]])
        out[k, :3, :3], out[k, :3, 3], out[k, 3, 3] = R, p, 1.0
    return out


CONFIGS = {
    "current": {},
    "sparse_source": {"dense_source": False},
    "sparse_source_ppv_5": {"dense_source": False, "max_points_per_voxel": 5},
    "sparse_ppv_5_conv_1e-2": {"dense_source": False, "max_points_per_voxel": 5,
                               "convergence_criterion": 1e-2},
    "sparse_ppv_5_iters_20": {"dense_source": False, "max_points_per_voxel": 5,
                              "max_num_iterations": 20},
    "sparse_source_voxel_0.4": {"dense_source": False, "voxel_size": 0.4},
    "sparse_source_voxel_0.3": {"dense_source": False, "voxel_size": 0.3},
    "iters_50": {"max_num_iterations": 50},
    "conv_1e-2": {"convergence_criterion": 1e-2},
    "voxel_1.0": {"voxel_size": 1.0},
    "ppv_5": {"max_points_per_voxel": 5},
    "voxel_0.8_ppv_5": {"voxel_size": 0.8, "max_points_per_voxel": 5},
    "conv_3e-3": {"convergence_criterion": 3e-3},
    "conv_5e-3": {"convergence_criterion": 5e-3},
    "conv_1e-2_ppv_5": {"convergence_criterion": 1e-2, "max_points_per_voxel": 5},
    "conv_3e-2": {"convergence_criterion": 3e-2},
    "conv_5e-3_iters_50": {"convergence_criterion": 5e-3, "max_num_iterations": 50},
    "conv_5e-3_sparse": {"convergence_criterion": 5e-3, "dense_source": False},
    "conv_5e-3_ppv_5": {"convergence_criterion": 5e-3, "max_points_per_voxel": 5},
    "conv_5e-3_fixed_0.3": {"convergence_criterion": 5e-3, "fixed_threshold": 0.3},
    "conv_5e-3_fixed_0.2": {"convergence_criterion": 5e-3, "fixed_threshold": 0.2},
    "conv_5e-3_iters_25": {"convergence_criterion": 5e-3, "max_num_iterations": 25},
    "voxel_1.0_ppv_5": {"voxel_size": 1.0, "max_points_per_voxel": 5},
}


def run(name: str, scans: list[Scan], truth: np.ndarray, bs: np.ndarray, base: OdometryConfig,
        start: np.ndarray) -> dict:
    cfg = dataclasses.replace(base, **CONFIGS[name])
    odo = LidarOdometry(cfg, sensor_pose_from_body(start, bs))
    cpu, pts, err = [], [], []
    for s, T in zip(scans, truth, strict=True):
        c0 = time.thread_time()
        res = odo.register(s)
        cpu.append((time.thread_time() - c0) * 1e3)
        pts.append(res.n_points)
        est = body_pose_from_sensor(res.pose_world, bs)[:3, 3]
        err.append(float(np.linalg.norm(est - T[:3, 3])))
    cpu_sorted = sorted(cpu)
    return {"config": name, "cpu_ms": statistics.median(cpu),
            "cpu_p95": cpu_sorted[int(0.95 * (len(cpu) - 1))], "cpu_max": cpu_sorted[-1],
            "points": statistics.median(pts),
            "err_max": max(err), "err_end": err[-1], "rejected": odo.n_rejected}


def hall_scans(seconds: float) -> tuple[list[Scan], np.ndarray, OdometryConfig, Lidar]:
    """The route's scans in hall_pair's hall with its LiDAR: (scans, true world-from-body
    at each mid-sweep, the mission's KISS-ICP settings, the LiDAR)."""
    mission = load_mission(ROOT / "missions" / "hall_pair.toml")
    w = make_hall(seed=0, long_axis=mission.world.hall_axis)
    lidar = Lidar(LidarConfig(points=mission.sensor.points, range=mission.sensor.range,
                              threads=1, no_return=True,
                              mount_pitch_deg=mission.sensor.mount_pitch), w.scene)
    period = 1.0 / mission.sensor.rate
    t = np.arange(0.0, seconds, period)
    starts, ends = body_path(t), body_path(t + period)
    scans = []
    for k, tk in enumerate(t):
        pts, times = lidar.scan(lidar.sensor_pose(starts[k]), lidar.sensor_pose(ends[k]))
        scans.append(Scan(int(round(tk * 1e9)), pts, times))
    base = OdometryConfig(max_range=mission.sensor.range, min_range=mission.sensor.min_range,
                          voxel_size=mission.map.icp_voxel, scan_period_s=period)
    return scans, body_path(t + period / 2), base, lidar


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--configs", default=",".join(CONFIGS))
    args = ap.parse_args()
    scans, truth, base, lidar = hall_scans(args.seconds)
    print(f"{len(scans)} scans, {statistics.median(len(s.points) for s in scans)} points each")
    print("| config | CPU ms/scan median / p95 / max | source points | max error m "
          "| final error m | rejected |")
    print("|---|---|---|---|---|---|")
    for name in args.configs.split(","):
        r = run(name, scans, truth, lidar.body_from_sensor, base, body_path(np.zeros(1))[0])
        print(f"| {r['config']} | {r['cpu_ms']:.1f} / {r['cpu_p95']:.0f} / {r['cpu_max']:.0f} "
              f"| {r['points']:.0f} | {r['err_max']:.3f} "
              f"| {r['err_end']:.3f} | {r['rejected']} |", flush=True)


if __name__ == "__main__":
    main()
