"""What one agent writes to the MCAP log, on the topics of :mod:`fp_flight.logging.topics`.

Rates: state and setpoint every control tick; pose and ``/tf`` per scan; the scan itself
every ``logging.scan_every``-th scan; map snapshot (``/uav{i}/map_grid``) and map stats
every ``logging.map_period`` s; target, path and FP internals per plan; frontiers and
viewpoints (at most ~500 of each) every 2nd plan; a soft-clustering frame every 5th FP
plan; MAVLink both ways when
``logging.mavlink``. All positions world ENU metres; yaw in the log is radians.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.transform import Rotation

from fp_flight.clock import NS_PER_S, Clock
from fp_flight.geometry import body_pose_from_sensor
from fp_flight.logging import LogWriter, messages, scene, topics, yaw_quat
from fp_flight.mission import Mission
from fp_flight.perception import OCCUPIED, UNKNOWN
from fp_flight.perception.scan import Scan

if TYPE_CHECKING:
    from fp_flight.control.limiter import LimitedSetpoint
    from fp_flight.perception import OdometryResult, VoxelMap
    from fp_flight.planning_round import Plan
    from fp_flight.vehicle import LinkEvent, VehicleState

RESPONSIBILITY_EVERY = 5
MAX_SCENE_POINTS = 500
SCENE_EVERY = 2


class AgentLog:
    """Logs one agent's activity through a shared :class:`LogWriter`."""

    def __init__(self, writer: LogWriter, drone_id: int, mission: Mission, clock: Clock,
                 body_from_sensor: np.ndarray) -> None:
        self.w = writer
        self.clock = clock
        self.body_from_sensor = body_from_sensor
        self.i = drone_id
        self.cfg = mission.logging
        lo, hi = mission.world.bounds()
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.volume_voxels = float(np.prod(np.floor((self.hi - self.lo) / mission.map.voxel)))
        self._next_map_ns = 0
        self._scans = 0
        self._fp_plans = 0
        self._plans = 0
        self._mount_sent = False

    def topic(self, leaf: str) -> str:
        return topics.uav(self.i, leaf)

    # ----------------------------------------------------------------- ticks
    def vehicle_state(self, now: int, st: VehicleState) -> None:
        """The vehicle's state (world ENU, as the link reports it), every control tick."""
        self.w.message(self.topic("state"), now, messages.state(
            st.position, st.velocity, math.radians(st.yaw_deg), st.mode, st.armed, st.landed,
            st.in_control))

    def map_maybe(self, now: int, voxel_map: VoxelMap, n_frontiers: int) -> None:
        """A snapshot of ``voxel_map`` when one is due (from the thread that owns the map);
        ``n_frontiers`` goes into the map stats."""
        if now >= self._next_map_ns:
            self._next_map_ns = now + int(self.cfg.map_period * NS_PER_S)
            self.map_snapshot(now, voxel_map, n_frontiers)

    def setpoint(self, sp: LimitedSetpoint) -> None:
        self.w.message(self.topic("setpoint"), sp.t_ns, messages.setpoint(
            sp.position, sp.velocity, math.radians(sp.yaw_deg), sp.limited))

    def scan(self, scan: Scan, res: OdometryResult) -> None:
        t = self.clock.now_ns()  # the sensor stamps scans on its own clock
        if not self._mount_sent:
            self._mount_sent = True
            m = self.body_from_sensor
            self.w.transform(t, topics.body_frame(self.i), topics.lidar_frame(self.i),
                             m[:3, 3], _quat(m[:3, :3]))
        if res.ok:
            body = body_pose_from_sensor(res.pose_world, self.body_from_sensor)
            q = _quat(body[:3, :3])
            self.w.pose(self.topic("pose"), t, body[:3, 3], q)
            self.w.transform(t, "world", topics.body_frame(self.i), body[:3, 3], q)
        self._scans += 1
        if self.cfg.scan_every and self._scans % self.cfg.scan_every == 0:
            self.w.point_cloud(self.topic("scan"), t, topics.lidar_frame(self.i), scan.points,
                               channels={"t": scan.times})

    def map_snapshot(self, now: int, voxel_map: VoxelMap, n_frontiers: int) -> None:
        """Map stats and the voxel grid of the mission bounds, from one dense crop (the
        counts of known and occupied voxels are those of ``known_centers`` /
        ``occupied_centers`` over the same bounds)."""
        m = voxel_map
        origin, states = m.dense(self.lo, self.hi)
        n_known = int(np.count_nonzero(states != UNKNOWN))
        n_occ = int(np.count_nonzero(states == OCCUPIED))
        self.w.message(self.topic("map_stats"), now, messages.map_stats(
            n_known, n_known - n_occ, n_occ, n_frontiers,
            min(1.0, n_known / max(self.volume_voxels, 1.0))))
        # VoxelGrid cells: 0 unknown, 1 free, 2 occupied (the map's own state codes),
        # indexed [z, y, x]
        grid = np.ascontiguousarray(states.transpose(2, 1, 0)).view(np.uint8)
        self.w.voxel_grid(self.topic("map_grid"), now, grid, origin, m.voxel)

    # ------------------------------------------------------------------ plans
    def plan(self, now: int, plan: Plan) -> None:
        t = now
        self._plans += 1
        if self._plans % SCENE_EVERY == 1:
            self._frontier_scenes(t, plan)
        self._plan_scenes(t, plan)

    def _frontier_scenes(self, t: int, plan: Plan) -> None:
        """Frontiers and viewpoints (the heavy scenes: every ``SCENE_EVERY``-th plan)."""
        if len(plan.frontiers):
            f = plan.frontiers[::_stride(len(plan.frontiers))]
            self.w.scene(self.topic("frontiers"), t,
                         [scene.cubes("frontiers", t, f, 0.2, (1.0, 0.6, 0.0, 0.6))],
                         delete_all=True)
        vps = plan.viewpoints
        if vps is not None and len(vps.positions):
            value = plan.priorities.joint if plan.priorities is not None else plan.gains
            k = _stride(len(value))
            pos, colors = vps.positions[::k], scene.ramp(value)[::k]
            ents = [scene.spheres("priority", t, pos, 0.25, colors)]
            if plan.priorities is not None and len(plan.priorities.weights):
                labels = np.argmax(plan.priorities.responsibilities, axis=1)[::k]
                ents.append(scene.spheres("cluster", t, pos + [0, 0, 0.3], 0.2,
                                          scene.cluster_colors(labels)))
            self.w.scene(self.topic("viewpoints"), t, ents, delete_all=True)

    def _plan_scenes(self, t: int, plan: Plan) -> None:
        """Target, path and FP internals of every plan."""
        if plan.target is not None:
            q = yaw_quat(math.radians(plan.target_yaw_deg))
            self.w.scene(self.topic("target"), t, [
                scene.spheres("target", t, plan.target[None], 0.5, (1.0, 0.0, 0.0, 1.0)),
                scene.arrow("heading", t, plan.target, q)], delete_all=True)
        if plan.path is not None:
            self.w.scene(self.topic("path"), t, [scene.line_strip("path", t, plan.path)],
                         delete_all=True)
        pr = plan.priorities
        if pr is not None:
            best = -1 if plan.best is None else int(plan.best)
            joint_best = float(pr.joint[best]) if best >= 0 else 0.0
            self.w.message(self.topic("fp"), t, messages.fp_step(
                len(pr.joint), pr.means, pr.weights, pr.component, pr.latency_ms, best,
                joint_best))
            self._fp_plans += 1
            if self._fp_plans % RESPONSIBILITY_EVERY == 1 and len(pr.weights):
                self.w.message(self.topic("fp/responsibility"), t, messages.responsibility(
                    pr.positions, pr.responsibilities, pr.means, pr.weights))

    # ------------------------------------------------------------ vehicle link
    def mavlink(self, direction: str, msg: Any) -> None:
        if not self.cfg.mavlink:
            return
        try:
            body = messages.mavlink(msg)
        except Exception:  # a message pymavlink cannot dict-ify is not worth a crash
            return
        self.w.message(self.topic(f"mavlink/{direction}"), self.clock.now_ns(), body)

    def comms(self, now: int, records: list[dict[str, Any]]) -> None:
        """Per-link cumulative counters (``TeamComms.log_records()``) on ``/uav{i}/comms``."""
        for rec in records:
            self.w.message(self.topic("comms"), now, rec)

    def link_event(self, ev: LinkEvent) -> None:
        self.w.text(ev.t_ns, ev.level, f"uav{self.i}", ev.text, drone=self.i)

    def event(self, t_ns: int, level: str, text: str) -> None:
        self.w.text(t_ns, level, f"uav{self.i}", text, drone=self.i)


def _stride(n: int) -> int:
    """Log every k-th of ``n`` items: about ``MAX_SCENE_POINTS``, to keep scenes small."""
    return max(1, n // MAX_SCENE_POINTS)


def _quat(r: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) of a 3x3 rotation matrix."""
    return Rotation.from_matrix(r).as_quat()
