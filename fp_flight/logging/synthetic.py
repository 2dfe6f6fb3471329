"""A synthetic flight log: every catalogue topic at realistic rates, for tests, benchmarks
and working on the review without an emulator run.

Drones fly between random waypoints in a 50 x 50 m area within ``v_max`` and ``a_max``
(world ENU); the "estimate" drifts from the "truth" by a random walk; coverage rises as
1 - exp(-t / tau). Rates per drone: setpoint, state and MAVLink tx at 20 Hz; pose, tf,
truth pose and MAVLink rx (LOCAL_POSITION_NED 10 Hz, ATTITUDE 10 Hz, HEARTBEAT 1 Hz) at
10 Hz; scans every ``scan_period_s`` (``scan_points`` points); map snapshots (point
cloud and voxel grid) every ``map_period_s``; map_stats, fp, comms, frontiers,
viewpoints, target, path at 1 Hz; a soft-clustering frame every 10 s. Not physics - just
plausible numbers in the right shape.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fp_flight.logging import scene, topics
from fp_flight.logging.encode import yaw_quat
from fp_flight.logging.run_info import mission_message, run_metadata
from fp_flight.logging.writer import LogStats, LogWriter
from fp_flight.mission import Mission, mission_from_dict

TICK_HZ = 20


@dataclass(frozen=True)
class SyntheticFlight:
    """Shape of the synthetic flight."""

    drones: int = 2
    duration_s: float = 30.0
    seed: int = 0
    truth: bool = True
    scan_points: int = 20_000
    scan_period_s: float = 1.0
    map_period_s: float = 2.0
    v_max: float = 1.0
    a_max: float = 1.0
    name: str = "synthetic"
    fp: bool = True


def _trajectories(cfg: SyntheticFlight, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Commanded and achieved positions/velocities, (drones, ticks, 3), and yaw."""
    n = int(cfg.duration_s * TICK_HZ) + 1
    dt = 1.0 / TICK_HZ
    pos = np.zeros((cfg.drones, n, 3))
    vel = np.zeros((cfg.drones, n, 3))
    cmd_v = np.zeros((cfg.drones, n, 3))
    p = np.column_stack([np.full(cfg.drones, 1.0), 1.0 + 2.0 * np.arange(cfg.drones),
                         np.zeros(cfg.drones)])
    v = np.zeros((cfg.drones, 3))
    goal = np.column_stack([rng.uniform(3, 47, cfg.drones), rng.uniform(3, 47, cfg.drones),
                            np.full(cfg.drones, 1.5)])
    for k in range(n):
        d = goal - p
        dist = np.linalg.norm(d, axis=1, keepdims=True)
        reached = dist[:, 0] < 1.0
        if reached.any():
            goal[reached, :2] = rng.uniform(3, 47, (int(reached.sum()), 2))
        want = d / np.maximum(dist, 1e-9) * np.minimum(cfg.v_max, dist)
        dv = want - v
        dvn = np.linalg.norm(dv, axis=1, keepdims=True)
        v_cmd = v + dv * np.minimum(1.0, cfg.a_max * dt / np.maximum(dvn, 1e-9))
        cmd_v[:, k] = v_cmd
        v = v + 0.6 * (v_cmd - v)
        p = p + v * dt
        pos[:, k], vel[:, k] = p, v
    yaw = np.arctan2(vel[..., 1], vel[..., 0])
    return pos, vel, cmd_v, yaw


def write_synthetic_log(path: str | Path, cfg: SyntheticFlight = SyntheticFlight(),
                        **writer_kw: object) -> LogStats:
    """Write a synthetic flight to ``path``; returns the writer's final stats."""
    rng = np.random.default_rng(cfg.seed)
    mission: Mission = mission_from_dict({
        "name": cfg.name, "seed": cfg.seed, "team": {"count": cfg.drones},
        "limits": {"v_max": cfg.v_max, "a_max": cfg.a_max},
        "planner": {"fp": cfg.fp}, "world": {"size": [50.0, 50.0]}}, "synthetic")
    text = f'name = "{cfg.name}"\nseed = {cfg.seed}\n[team]\ncount = {cfg.drones}\n'
    log = LogWriter(path, run_metadata(mission, mission_text=text), **writer_kw)  # type: ignore[arg-type]
    pos, vel, cmd_v, yaw = _trajectories(cfg, rng)
    drift = np.cumsum(rng.normal(0, 0.002, pos.shape), axis=1)
    trees = np.column_stack([rng.uniform(0, 50, 400), rng.uniform(0, 50, 400)])
    tau = cfg.duration_s / 3.5
    counters = np.zeros((cfg.drones, cfg.drones, 5), dtype=np.int64)
    log.write(topics.MISSION, "fp_flight.Mission", mission_message(mission), 0)
    log.text(0, "info", "mission", f"synthetic flight of {cfg.drones} drones")
    for i in range(cfg.drones):
        log.transform(0, topics.body_frame(i), topics.lidar_frame(i), (0.0, 0.0, 0.1))
    scan_every = max(1, round(cfg.scan_period_s * TICK_HZ))
    map_every = max(1, round(cfg.map_period_s * TICK_HZ))
    seen = np.zeros(len(trees), dtype=bool)
    gy, gx = (np.mgrid[0:250, 0:250] + 0.5) * 0.2          # 50 x 50 m at 0.2 m, 2 m high
    tree_grid = np.ones((10, 250, 250), dtype=np.uint8)    # free, trees occupied
    ti = np.clip((trees / 0.2).astype(int), 0, 249)
    tree_grid[:, ti[:, 1], ti[:, 0]] = 2
    for k in range(pos.shape[1]):
        t_ns = k * 1_000_000_000 // TICK_HZ
        t = k / TICK_HZ
        cover = 1.0 - math.exp(-t / tau)
        mode = "TAKEOFF" if t < 3 else ("LAND" if t > cfg.duration_s - 3 else "OFFBOARD")
        for i in range(cfg.drones):
            p, v, y = pos[i, k], vel[i, k], float(yaw[i, k])
            est = p + drift[i, k]
            q = yaw_quat(y)
            log.write(topics.uav(i, "setpoint"), "fp_flight.Setpoint", {
                "position": p + cmd_v[i, k] * 0.05, "velocity": cmd_v[i, k],
                "acceleration": (cmd_v[i, k] - vel[i, k - 1]) * TICK_HZ if k else [0, 0, 0],
                "yaw": y, "limited": bool(np.linalg.norm(cmd_v[i, k]) >= cfg.v_max - 1e-6)},
                t_ns)
            log.write(topics.uav(i, "state"), "fp_flight.VehicleState", {
                "position": est, "velocity": v, "yaw": y, "mode": mode, "armed": True,
                "landed": False, "in_control": mode == "OFFBOARD"}, t_ns)
            log.write(topics.uav(i, "mavlink/tx"), "fp_flight.Mavlink", {
                "msgid": 84, "name": "SET_POSITION_TARGET_LOCAL_NED", "fields": {
                    "time_boot_ms": int(t * 1000), "coordinate_frame": 1,
                    "type_mask": 3064, "x": float(p[1]), "y": float(p[0]), "z": -float(p[2]),
                    "vx": float(v[1]), "vy": float(v[0]), "vz": -float(v[2]),
                    "yaw": math.pi / 2 - y}}, t_ns)
            if k % 2 == 0:
                log.pose(topics.uav(i, "pose"), t_ns, est, q)
                log.transform(t_ns, "world", topics.body_frame(i), est, q)
                if cfg.truth:
                    log.pose(topics.truth_pose(i), t_ns, p, q)
                log.write(topics.uav(i, "mavlink/rx"), "fp_flight.Mavlink", {
                    "msgid": 32, "name": "LOCAL_POSITION_NED", "fields": {
                        "time_boot_ms": int(t * 1000), "x": float(p[1]), "y": float(p[0]),
                        "z": -float(p[2]), "vx": float(v[1]), "vy": float(v[0]),
                        "vz": -float(v[2])}}, t_ns)
                log.write(topics.uav(i, "mavlink/rx"), "fp_flight.Mavlink", {
                    "msgid": 30, "name": "ATTITUDE", "fields": {
                        "time_boot_ms": int(t * 1000), "roll": 0.0, "pitch": 0.0,
                        "yaw": math.pi / 2 - y, "rollspeed": 0.0, "pitchspeed": 0.0,
                        "yawspeed": 0.0}}, t_ns)
            if k % scan_every == 0 and cfg.scan_points:
                r = rng.uniform(1.0, 10.0, cfg.scan_points)
                az = rng.uniform(-math.pi, math.pi, cfg.scan_points)
                el = rng.uniform(-0.12, 0.9, cfg.scan_points)
                pts = np.column_stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az),
                                       r * np.sin(el)])
                log.point_cloud(topics.uav(i, "scan"), t_ns, topics.lidar_frame(i), pts,
                                {"t": np.linspace(0, 0.1, cfg.scan_points)})
            if k % TICK_HZ == 0:
                seen |= np.linalg.norm(trees - p[:2], axis=1) < 10.0
                vps = np.column_stack([rng.uniform(0, 50, (60, 2)), np.full(60, 1.5)])
                prio = rng.random(60)
                lab = rng.integers(0, 5, 60)
                n_comp = int(rng.integers(3, 9))
                w = rng.dirichlet(np.ones(n_comp))
                log.write(topics.uav(i, "map_stats"), "fp_flight.MapStats", {
                    "known": int(150_000 * cover), "free": int(140_000 * cover),
                    "occupied": int(10_000 * cover), "frontiers": int(2000 * (1 - cover)),
                    "coverage_estimate": cover * 0.97}, t_ns)
                log.write(topics.uav(i, "fp"), "fp_flight.FpStep", {
                    "n_viewpoints": 60, "n_components": n_comp,
                    "component": int(rng.integers(0, n_comp)),
                    "means": rng.uniform(0, 50, (n_comp, 3)), "weights": w,
                    "latency_ms": float(5 + 40 * cover + rng.normal(0, 2)),
                    "best": int(np.argmax(prio)), "joint_best": float(prio.max())}, t_ns)
                log.scene(topics.uav(i, "frontiers"), t_ns,
                          [scene.cubes("frontiers", t_ns, vps + 0.5, 0.2)])
                log.scene(topics.uav(i, "viewpoints"), t_ns, [
                    scene.spheres("priority", t_ns, vps, 0.3, scene.ramp(prio)),
                    scene.spheres("cluster", t_ns, vps + [0, 0, 0.4], 0.3,
                                  scene.cluster_colors(lab))])
                best = vps[int(np.argmax(prio))]
                log.scene(topics.uav(i, "target"), t_ns, [scene.spheres("target", t_ns, best,
                                                                         0.5, (1, 0, 0, 1))])
                log.scene(topics.uav(i, "path"), t_ns, [scene.line_strip(
                    "path", t_ns, np.linspace(p, best, 10))])
                for j in range(cfg.drones):
                    if j == i:
                        continue
                    counters[i, j] += [900 + 100 * j, 850 + 100 * i, 10, 9, 0]
                    if rng.random() < 0.05:
                        counters[i, j, 4] += 1
                    bt, br, pt, pr, dr = (int(c) for c in counters[i, j])
                    log.write(topics.uav(i, "comms"), "fp_flight.CommsLink", {
                        "peer": f"uav{j}", "bytes_tx": bt, "bytes_rx": br, "packets_tx": pt,
                        "packets_rx": pr, "dropped": dr, "reason": "loss" if dr else ""},
                        t_ns)
                log.write(topics.uav(i, "mavlink/rx"), "fp_flight.Mavlink", {
                    "msgid": 0, "name": "HEARTBEAT", "fields": {
                        "type": 2, "autopilot": 12, "base_mode": 157, "custom_mode": 6,
                        "system_status": 4}}, t_ns)
            if k % (10 * TICK_HZ) == 0:
                log.write(topics.uav(i, "fp/responsibility"), "fp_flight.FpResponsibility", {
                    "positions": vps, "responsibilities": rng.dirichlet(np.ones(5), len(vps)),
                    "means": rng.uniform(0, 50, (5, 3)), "weights": rng.dirichlet(np.ones(5))},
                    t_ns)
            if k % map_every == 0:
                known = np.hypot(gx - p[0], gy - p[1]) < 10.0 + 20.0 * cover
                log.voxel_grid(topics.uav(i, "map_grid"), t_ns,
                               np.where(known, tree_grid, 0).astype(np.uint8), (0.0, 0.0, 0.5),
                               0.2)
                occ = trees[seen]
                col = np.repeat(occ, 20, axis=0)
                cloud = np.column_stack([col, np.tile(np.linspace(0, 3, 20), len(occ))])
                log.point_cloud(topics.uav(i, "map"), t_ns, "world", cloud)
        if k % TICK_HZ == 0:
            if cfg.truth:
                log.write(topics.TRUTH_COVERAGE, "fp_flight.Coverage", {
                    "team": cover, "per_drone": [cover / cfg.drones * 1.3] * cfg.drones},
                    t_ns)
            if k % (10 * TICK_HZ) == 0:
                for i in range(cfg.drones):
                    log.text(t_ns, "info", "agent", f"uav{i} t={t:.0f}s coverage {cover:.2f}",
                             drone=i)
    return log.close()
