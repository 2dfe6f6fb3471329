"""``fp-flight replay REC.mcap --topic /livox/lidar [--imu /livox/imu] --mission M.toml``:
perception, frontiers and Frontier Prioritization run offline over a ROS 2 recording, then
our log and its review.

The recording's ``sensor_msgs/msg/PointCloud2`` messages (CDR) are decoded by the mcap
ROS 2 decoder (``mcap-ros2-support``); any field layout with float ``x``, ``y``, ``z`` is
taken (the Livox driver's x, y, z, intensity, tag, line, timestamp included); a
``timestamp`` (or ``offset_time``/``t``/``time``) field gives each point's time in the
sweep (ns or s, told apart by magnitude), else the points are spread over the sensor's
period. Points at the origin (Livox's no-return) and non-finite ones are dropped and
counted. Each cloud becomes a :class:`~fp_flight.perception.scan.Scan` at mission time
``header.stamp - first header.stamp``; KISS-ICP (the agent's odometry) places it, starting
at drone 0's start pose with the mission's LiDAR mount, or, with ``--imu``, levelled by the
mean accelerometer reading (``sensor_msgs/msg/Imu``) of the recording's first 0.5 s (yaw 0).
The map, the frontiers and one planning round (viewpoints, gains, FP, the planner's choice)
every ``--plan-every`` s of recording are what the agent computes and are logged as it logs
them, to ``OUT/<recording>.replay.mcap`` (log time: the recording's UTC stamps); the review
of that log goes to ``OUT/<recording>.review/``; the final map to ``.map.ply``.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fp_flight.agent_log import AgentLog
from fp_flight.clock import NS_PER_S, ManualClock
from fp_flight.errors import BadInput
from fp_flight.geometry import mount_transform, pose_matrix
from fp_flight.logging.reader import check_mcap
from fp_flight.mission import Mission, load_mission
from fp_flight.perception import FrontierTracker, LidarOdometry, OdometryConfig, VoxelMap
from fp_flight.perception.axis_limit import ray_limits
from fp_flight.perception.open3d_interop import save_ply
from fp_flight.perception.scan import Scan
from fp_flight.planning_round import Plan, PlanningRound, Snapshot, planning_crop
from fp_flight.wiring import open_log

# sensor_msgs/msg/PointField datatypes -> numpy
_POINT_FIELD = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_TIME_FIELDS = ("timestamp", "offset_time", "t", "time")
LEVEL_WINDOW_NS = NS_PER_S // 2


@dataclass
class ReplayStats:
    """What a replay did: clouds read, scans registered, points dropped (origin or
    non-finite), clouds that could not be decoded, odometry failures, planning rounds."""

    clouds: int = 0
    scans: int = 0
    dropped_points: int = 0
    bad_clouds: int = 0
    odometry_failures: int = 0
    plans: int = 0
    imu_messages: int = 0


def cloud_points(msg: Any, period_s: float) -> tuple[np.ndarray, np.ndarray, int]:
    """(points (N, 3) float32 sensor frame m, times (N,) s since the sweep start, dropped)
    of a decoded ``sensor_msgs/msg/PointCloud2``. ``ValueError`` if it has no x, y, z."""
    fields = {f.name: f for f in msg.fields}
    if not {"x", "y", "z"} <= fields.keys():
        raise ValueError(f"no x, y, z fields (has {sorted(fields)})")
    order = ">" if msg.is_bigendian else "<"
    step, n = int(msg.point_step), int(msg.width) * int(msg.height)
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if step <= 0 or raw.size < n * step:
        raise ValueError(f"{raw.size} data bytes for {n} points of {step} bytes")
    rows = raw[:n * step].reshape(n, step)

    def column(name: str) -> np.ndarray:
        f = fields[name]
        dt = np.dtype(order + _POINT_FIELD[int(f.datatype)])
        off = int(f.offset)
        if off + dt.itemsize > step:
            raise ValueError(f"field {name!r} runs past the point step")
        return np.ascontiguousarray(rows[:, off:off + dt.itemsize]).view(dt).reshape(-1)

    pts = np.stack([column(a).astype(np.float32) for a in "xyz"], axis=1)
    name = next((t for t in _TIME_FIELDS if t in fields), None)
    if name is not None:
        t = column(name).astype(np.float64)
        t = t - t.min() if t.size else t
        span = float(t.max()) if t.size else 0.0
        times = (t / 1e9 if span > 10.0 else t).astype(np.float32)   # ns vs s
    else:
        times = np.linspace(0.0, period_s, n, endpoint=False, dtype=np.float32)
    keep = np.isfinite(pts).all(axis=1) & (np.abs(pts).sum(axis=1) > 0)
    return pts[keep], times[keep], int(n - np.count_nonzero(keep))


def _stamp_ns(msg: Any, fallback: int) -> int:
    st = getattr(getattr(msg, "header", None), "stamp", None)
    ns = int(st.sec) * NS_PER_S + int(st.nanosec) if st is not None else 0
    return ns if ns > 0 else fallback


def level_rotation(accel: np.ndarray) -> np.ndarray:
    """3x3 rotation taking the sensor frame to a level one (yaw 0): the measured specific
    force ``accel`` (3,) (m/s^2, +g upwards at rest) goes to +z."""
    a = np.asarray(accel, float) / max(float(np.linalg.norm(accel)), 1e-9)
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(a, z), float(np.dot(a, z))
    if np.linalg.norm(v) < 1e-9:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def _messages(path: Path, topics: list[str]):  # noqa: ANN202 - iterator of McapROS2Message
    from mcap.exceptions import McapError
    from mcap_ros2.reader import read_ros2_messages

    try:
        yield from read_ros2_messages(str(path), topics=topics, log_time_order=False)
    except (McapError, ValueError, EOFError) as err:   # a recording cut short: keep what came
        print(f"fp-flight replay: {path}: reading stopped: {type(err).__name__}: {err}")


def _initial_pose(mission: Mission, path: Path, imu_topic: str | None,
                  stats: ReplayStats) -> np.ndarray:
    start = mission.team.start_poses()[0]
    position = np.array([start.x, start.y, start.z], float)
    if imu_topic is None:
        return pose_matrix(position, math.radians(start.yaw)) @ mount_transform(
            math.radians(mission.sensor.mount_pitch))
    acc, t0 = [], None
    for m in _messages(path, [imu_topic]):
        t = _stamp_ns(m.ros_msg, m.log_time_ns)
        t0 = t if t0 is None else t0
        if t - t0 > LEVEL_WINDOW_NS:
            break
        a = m.ros_msg.linear_acceleration
        acc.append((a.x, a.y, a.z))
    stats.imu_messages = len(acc)
    if not acc:
        raise BadInput(f"--imu {imu_topic}: no sensor_msgs/msg/Imu messages in {path}")
    pose = np.eye(4)
    pose[:3, :3] = level_rotation(np.mean(acc, axis=0))
    pose[:3, 3] = position
    return pose


def replay(recording: Path, topic: str, mission: Mission, mission_text: str, out: Path,
           imu_topic: str | None = None, plan_every_s: float = 1.0) -> tuple[Path, ReplayStats]:
    """Replay ``topic`` of ``recording`` (see the module docstring); returns (our log, stats)."""
    recording = check_mcap(recording)
    stats = ReplayStats()
    period = 1.0 / mission.sensor.rate
    lo, hi = (np.asarray(b, float) for b in mission.world.bounds())
    z_lo, z_hi = mission.limits.altitude
    band = (np.array([lo[0], lo[1], z_lo]), np.array([hi[0], hi[1], z_hi]))
    clearance = mission.team.drone_radius + mission.limits.safety_margin
    vmap = VoxelMap(voxel=mission.map.voxel, bounds=(lo, hi), source_id=0)
    frontiers = FrontierTracker(vmap, (lo, hi))
    odometry = LidarOdometry(OdometryConfig.of_mission(mission),
                             _initial_pose(mission, recording, imu_topic, stats))
    planning = PlanningRound(mission, 0, clearance, band)
    out.mkdir(parents=True, exist_ok=True)
    clock = ManualClock()
    log_path = out / f"{recording.stem}.replay.mcap"
    log = agent_log = None
    first = None
    next_plan = 0
    target: np.ndarray | None = None
    position = np.zeros(3)
    try:
        for m in _messages(recording, [topic]):
            stats.clouds += 1
            stamp = _stamp_ns(m.ros_msg, m.log_time_ns)
            if first is None:
                first = stamp
                log = open_log(log_path, mission, "replay", mission_text, epoch_ns=first,
                               recording=str(recording), topic=topic, imu=imu_topic or "")
                agent_log = AgentLog(log, 0, mission, clock, np.eye(4) if imu_topic else
                                     mount_transform(math.radians(mission.sensor.mount_pitch)))
            now = max(stamp - first, clock.now_ns())
            clock.set(now)
            try:
                pts, times, dropped = cloud_points(m.ros_msg, period)
            except (ValueError, KeyError, AttributeError) as err:
                stats.bad_clouds += 1
                log.text(now, "warning", "replay", f"cloud {stats.clouds} skipped: {err}")
                continue
            stats.dropped_points += dropped
            scan = Scan(stamp_ns=now, points=pts, times=times)
            res = odometry.register(scan)
            agent_log.scan(scan, res)
            if not res.ok:
                stats.odometry_failures += 1
                continue
            stats.scans += 1
            position = res.pose_world[:3, 3].copy()
            limit = ray_limits(res.origin_world, res.points_world, mission.map.axis_range)
            vmap.integrate(res.origin_world, res.points_world, mission.sensor.range, limit)
            f, d = frontiers.update()
            agent_log.map_maybe(now, vmap, len(f))
            if now >= next_plan:
                next_plan = now + int(plan_every_s * NS_PER_S)
                plan = _plan(planning, vmap, now, position, f, d, clearance, target)
                target = plan.target
                stats.plans += 1
                agent_log.plan(now, plan)
        if log is None:
            raise BadInput(f"{recording}: no messages on {topic!r} (sensor_msgs/msg/PointCloud2)")
        agent_log.map_snapshot(clock.now_ns(), vmap, len(frontiers.frontiers))
        log.text(clock.now_ns(), "info", "replay", f"replayed {stats}")
    finally:
        if log is not None:
            log.close()
    save_ply(vmap, out / f"{recording.stem}.replay", frontiers.frontiers)
    return log_path, stats


def _plan(planning: PlanningRound, vmap: VoxelMap, now: int, position: np.ndarray,
          f: np.ndarray, d: np.ndarray, clearance: float, target: np.ndarray | None) -> Plan:
    bounds = vmap.bounds
    assert bounds is not None  # the replay's map is built with the mission bounds
    snap = Snapshot(stamp_ns=now, position=position, frontiers=f.copy(), directions=d.copy(),
                    crop=planning_crop(vmap, bounds, position, clearance), bounds=bounds,
                    velocity=np.zeros(3), peers=[], peer_viewpoints=[])
    return planning.run(snap, np.zeros((0, 3)), target)


def replay_cli(args: argparse.Namespace) -> int:
    """``fp-flight replay``: exit 0, or 2 for bad input (raised as BadInput)."""
    from fp_flight.review.cli import review_logs

    mission = load_mission(args.mission, args.overrides)
    if args.plan_every <= 0:
        raise BadInput("--plan-every: must be > 0 s")
    out = Path(args.out)
    log_path, stats = replay(Path(args.recording), args.topic, mission,
                             Path(args.mission).read_text(encoding="utf-8"), out,
                             args.imu, args.plan_every)
    d, _summaries, _bad = review_logs([log_path], str(out / f"{log_path.stem}.review"))
    print(f"replayed {stats.clouds} clouds of {args.topic}: {stats.scans} scans registered, "
          f"{stats.odometry_failures} rejected, {stats.bad_clouds} undecodable, "
          f"{stats.dropped_points} points dropped, {stats.plans} planning rounds")
    print(f"log: {log_path}  review: {d / 'report.html'}")
    return 0
