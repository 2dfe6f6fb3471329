"""The onboard loop of one drone: scans -> odometry -> map -> frontiers -> viewpoints and
gains -> Frontier Prioritization -> planner -> path -> limited setpoints -> MAVLink.

:class:`Agent` is steppable: ``step()`` runs one control tick (at the mission's setpoint
rate, >= 20 Hz). Perception (per scan), the exchange with peers and planning (viewpoints,
routed gains, prioritisation, target choice, path, every ``planner.replan_period``
seconds: :mod:`fp_flight.planning_round`) run inline in the tick in lockstep runs
(deterministic), or beside the control loop in real flights (``background=True``), so
setpoints keep streaming at the setpoint rate while a scan registers or a mixture fits:
a registration thread registers the newest scan as it arrives (KISS-ICP in a child
process, it holds the GIL: :mod:`fp_flight.perception.odometry_process`) and sends the
pose to a GPS-denied autopilot at once (:mod:`fp_flight.agent_scan_health`); one worker
thread maps the newest result, exchanges with peers, owns the map and what is built on it
and hands each planning round a :class:`Snapshot` for a planning thread (a round of
hundreds of ms no longer delays scans).

The scan watchdog (:mod:`fp_flight.scan_watchdog`, the mission's ``[watchdog]``; the
agent's actions in :mod:`fp_flight.agent_scan_health`) runs in every control tick, in both
modes: no valid scan for ``scan_timeout_s`` in flight -> the setpoint becomes a hold where
the drone stops (braking within the limits) and planning pauses; valid scans back ->
explore on from a fresh plan; none for ``land_after_s`` more -> land, RTL or hold on.
Each transition is an event on ``/uav{i}/events`` and ``/log``.

Frames: world ENU (metres) throughout; the vehicle link converts to the autopilot's NED.
Plans and setpoints are in the map's frame (the LiDAR odometry); the autopilot's local
frame agrees with it when the odometry feeds the autopilot's estimator (external vision on
PX4 / ArduPilot). Where it does not (the emulated autopilot reports ground truth) the
odometry's drift is measured and each setpoint shifted into the autopilot's frame
(:class:`~fp_flight.control.autopilot_frame.AutopilotFrame`). With ``map.odometry =
"autopilot"`` scans are placed with the autopilot's own poses (recorded every tick in a
:class:`~fp_flight.pose_history.PoseHistory`) and the map is in the autopilot's frame.
Angles: radians in :mod:`fp_flight.geometry`; ``*_deg`` values converted at the call.
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
from threadpoolctl import threadpool_limits

from fp_flight.agent_log import AgentLog
from fp_flight.agent_scan_health import ScanHealth
from fp_flight.agent_status import AgentStatus
from fp_flight.clock import NS_PER_S, Clock
from fp_flight.comms import PeerKind, TeamComms, agent_status
from fp_flight.control.autopilot_frame import AutopilotFrame
from fp_flight.control.limiter import Geofence, SetpointLimiter
from fp_flight.control.look_ahead import guard_stop
from fp_flight.control.paths import DenseCrop, path_blocked, remaining_path
from fp_flight.control.safe_moves import braking_run_first, safe_separation
from fp_flight.control.setpoint import Setpoint
from fp_flight.control.trajectory import LOOK_AHEAD_S, Trajectory
from fp_flight.fp import ViewpointSet
from fp_flight.geometry import body_pose_from_sensor, mount_transform, pose_matrix, yaw_of
from fp_flight.mission import Mission
from fp_flight.perception import FrontierTracker, LidarOdometry, OdometryConfig, VoxelMap
from fp_flight.perception.autopilot_odometry import AutopilotOdometry, attitude_source, pose_history
from fp_flight.perception.axis_limit import ray_limits
from fp_flight.perception.odometry import OdometryResult
from fp_flight.perception.odometry_process import OdometryProcess
from fp_flight.perception.scan import Scan
from fp_flight.perception.scan_source import ScanSource
from fp_flight.planners import separation_velocity
from fp_flight.planning_round import (
    Plan,
    PlanningRound,
    Snapshot,
    peer_viewpoints_of,
    peers_of,
    planning_crop,
)
from fp_flight.pose_history import PoseHistory
from fp_flight.scan_watchdog import ScanWatchdog
from fp_flight.vehicle import Phase, VehicleLink
from fp_flight.vehicle.external_nav import ExternalNavFeed

__all__ = ["Agent", "AgentStatus"]

NO_TARGET_DONE_S = 5.0
"""A drone with no reachable viewpoint for this long (s) has finished exploring."""
REACHED_TOLERANCE = 0.4
"""A target counts as reached within this distance (m)."""
SAME_TARGET_RADIUS = 0.3
"""A new plan's target this close (m) to the one being flown is the same target."""
COMMS_LOG_PERIOD_NS = NS_PER_S


class Agent(ScanHealth):
    """One drone's onboard loop (see the module docstring).

    ``log`` is an :class:`~fp_flight.logging.LogWriter` (or None); everything the agent
    does is logged through :class:`~fp_flight.agent_log.AgentLog`.
    """

    def __init__(
        self,
        mission: Mission,
        drone_id: int,
        link: VehicleLink,
        scans: ScanSource,
        clock: Clock,
        log: object | None = None,
        background: bool = False,
    ) -> None:
        self.mission = mission
        self.id = drone_id
        self.link = link
        self.scans = scans
        scans.expect_rate(mission.sensor.rate)  # tells forged stamps from the sensor's
        self.clock = clock
        self.background = background
        start = mission.team.start_poses()[drone_id]
        self.start_position = np.array([start.x, start.y, start.z], dtype=float)
        lo, hi = (np.asarray(b, dtype=float) for b in mission.world.bounds())
        self.bounds = (lo, hi)
        z_lo, z_hi = mission.limits.altitude
        self.flight_band = (np.array([lo[0], lo[1], z_lo]), np.array([hi[0], hi[1], z_hi]))
        self.visited = np.zeros((0, 3))
        self.clearance = mission.team.drone_radius + mission.limits.safety_margin
        # what may not be entered at all (m): the braking-run and separation checks
        self.hard_clearance = mission.team.drone_radius + mission.map.voxel
        self._look_ahead_s = LOOK_AHEAD_S if mission.limits.yaw_mode == "path" else None
        self.guard_stops = 0  # fly_unknown: stops short of unseen space ahead (_guard)
        self.T_body_sensor = mount_transform(math.radians(mission.sensor.mount_pitch))
        self.map = VoxelMap(voxel=mission.map.voxel, bounds=(lo, hi), source_id=drone_id)
        self.frontiers = FrontierTracker(self.map, (lo, hi))
        odometry = OdometryConfig.of_mission(mission)
        self.autopilot_poses: PoseHistory | None = None
        if mission.map.odometry == "autopilot":
            self.autopilot_poses = pose_history()
            self.odometry = AutopilotOdometry(odometry, self.T_body_sensor, self.autopilot_poses)
        else:
            # the odometry's rotation prior (map.attitude_prior): recorded only if used
            self.attitudes = pose_history() if mission.map.attitude_prior else None
            self._prior = None if self.attitudes is None else attitude_source(
                self.attitudes, self.T_body_sensor)
            # real flights: in a child process (KISS-ICP holds the GIL while it registers)
            self.odometry = (OdometryProcess if background else LidarOdometry)(
                odometry, pose_matrix(self.start_position, math.radians(start.yaw))
                @ self.T_body_sensor, self._prior)
        self.planning = PlanningRound(mission, drone_id, self.clearance, self.flight_band)
        # GPS-denied: every registered scan's pose goes to the autopilot's estimator
        self.external_nav = None if mission.autopilot.gps else ExternalNavFeed(link)
        self.autopilot_frame = AutopilotFrame()  # odometry drift off the autopilot's frame
        self.limiter = SetpointLimiter(
            mission.limits, Geofence.from_bounds(lo, hi, mission.limits.geofence_margin)
        )
        self.status = AgentStatus(position=self.start_position.copy(), yaw_deg=start.yaw)
        self.log = (AgentLog(log, drone_id, mission, clock, self.T_body_sensor)
                    if log is not None else None)
        if self.log is not None:
            link.on_message = self.log.mavlink
            link.on_event = self.log.link_event
        self._pose = pose_matrix(self.start_position, math.radians(start.yaw))
        self._plan: Plan | None = None
        self._trajectory: Trajectory | None = None
        self._flying_path = np.zeros((0, 3))
        self._flying_target = np.zeros(3)
        self._next_plan_ns = 0
        self._no_target_since: int | None = None
        self._was_ready = False
        self._started = False
        self._last_truthful: np.ndarray | None = None
        self._worker: threading.Thread | None = None
        self._registering: threading.Thread | None = None  # real flights: scans -> odometry
        self._registered: tuple[Scan, OdometryResult] | None = None  # for the worker to map
        self._registered_lock = threading.Lock()
        self._planner: ThreadPoolExecutor | None = None  # real flights: the planning thread
        self._pending: Future[Plan] | None = None  # its round in progress
        self._stop = threading.Event()
        self.comms: TeamComms | None = None
        self._peer_positions = np.zeros((0, 3))
        self._crop: DenseCrop | None = None  # the last plan's map crop, for the control loop
        self._next_comms_log = 0
        self.watchdog = ScanWatchdog(mission.watchdog)
        self._hold: tuple[np.ndarray, float] | None = None  # autopilot frame (m, deg)
        self._hold_rests = False  # the hold is where the drone came to rest
        self._reseeded_trip = 0  # the watchdog trip whose hold re-seeded the odometry
        self._worker_traceback = ""
        self._worker_failed = False  # its failure was acted on (logged, landing)

    def attach_comms(self, comms: TeamComms) -> None:
        """Share map deltas, status, targets and viewpoints with the team through
        ``comms`` (built on this agent's ``map``, e.g. with ``comms_for_mission``)."""
        self.comms = comms

    # ------------------------------------------------------------------ loop
    def step(self) -> None:
        """One control tick: read the vehicle, send a setpoint; inline (lockstep) also
        perceive, exchange with peers and plan when due."""
        now = self.clock.now_ns()
        self.link.update()
        if not self._started:
            self._started = True
            self.link.start()
            if self.background:
                self._planner = ThreadPoolExecutor(1, f"uav{self.id}-planning")
                self._registering = threading.Thread(target=self._register_loop, daemon=True,
                                                     name=f"uav{self.id}-odometry")
                self._registering.start()
                self._worker = threading.Thread(target=self._work, daemon=True,
                                                name=f"uav{self.id}-perception")
                self._worker.start()
        self._track_distance()
        st = self.link.state
        if st.connected and self.autopilot_poses is None:  # map frame -> autopilot's frame
            self.autopilot_frame.record(now, st.position)
            if self.attitudes is not None:
                self.attitudes.add(now, st.position, math.radians(st.yaw_deg),
                                   math.radians(st.roll_deg), math.radians(st.pitch_deg))
        elif st.connected:  # the map is in the autopilot's frame: its pose is ours
            yaw = math.radians(st.yaw_deg)
            self.autopilot_poses.add(now, st.position, yaw, math.radians(st.roll_deg),
                                     math.radians(st.pitch_deg))
            self._pose = pose_matrix(st.position, yaw)
        if self.status.worker_error is not None and not self._worker_failed:
            self._fail_safe(now)
        ready = self.link.phase == Phase.READY
        if ready and not self._was_ready:  # first control, or back from a pilot / link loss
            st = self.link.state
            self.limiter.reset(st.position, st.yaw_deg, now)
            self._next_plan_ns = now
            self._hold = None
            self._trajectory = None  # one from before would pull the drone back along it
        self._was_ready = ready
        if not self.background:
            self._think(now, ready)
        self._watch(now, ready)
        ready = self.link.phase == Phase.READY
        if ready:
            self._control(now)
        self.status.phase = self.link.phase.value
        if self.log is not None:
            self.log.vehicle_state(now, self.link.state)

    def _think(self, now: int, ready: bool) -> bool:
        """Scans -> odometry -> map, peers' messages, and a plan when one is due; the map
        and everything built on it are only touched here. True if there was work."""
        if self.background:  # registered by the registration thread: map the newest
            scans = self._take_registered()
            for scan, res in scans:
                self._map(scan, res)
        else:
            scans = self.scans.poll()
            for scan in scans:
                self._map(scan, self._register(scan))
        if self.comms is not None:
            self._exchange(now)
        if self.log is not None:
            self.log.map_maybe(now, self.map, self.status.n_frontiers)
        adopted = self._adopt_pending()
        if self.mission.limits.fly_unknown and (scans or adopted):  # what the sensor saw
            self._guard(self.clock.now_ns())
        if (not ready or now < self._next_plan_ns or self.watchdog.holding
                or self._pending is not None):
            return bool(scans) or adopted
        self._next_plan_ns = now + int(self.mission.planner.replan_period * NS_PER_S)
        snap = self._snapshot(now)
        self._crop = snap.crop  # replaced whole, never mutated: the control loop reads it
        current = self._plan.target if self._plan is not None else None
        if self._planner is None:  # lockstep: inline (then the guard, below)
            self._adopt(self.planning.run(snap, self.visited, current))
        else:  # a real flight: the round runs on the snapshot, the map thread perceives on
            self._pending = self._planner.submit(self.planning.run, snap, self.visited, current)
        if self.mission.limits.fly_unknown and self._planner is None:
            self._guard(self.clock.now_ns())
        return True

    def _adopt_pending(self) -> bool:
        """Real flights: adopt the plan the planning thread finished (its exception is
        raised here), unless a watchdog hold began meanwhile. True if one finished."""
        if self._pending is None or not self._pending.done():
            return False
        plan, self._pending = self._pending.result(), None
        if not self.watchdog.holding:
            self._adopt(plan)
        return True

    def _work(self) -> None:
        """Real flights: perception, the exchange and the planning rounds' hand-offs
        beside the control loop (module doc). If it or a planning round fails, the control
        loop holds and lands (:meth:`_fail_safe`)."""
        try:
            with threadpool_limits(limits=1):
                while not self._stop.is_set():
                    if not self._think(self.clock.now_ns(), self.link.phase == Phase.READY):
                        self._stop.wait(0.005)
        except Exception as err:  # noqa: BLE001 - the control loop lands the drone
            self._stopped_by(err)

    def _fail_safe(self, now: int) -> None:
        """The perception/planning thread died: log why, stop following the plan (the
        setpoint becomes a hold where the drone is) and land."""
        self._worker_failed = True
        self._trajectory = None
        if self.log is not None:
            self.log.event(now, "error", "perception/planning stopped, landing: "
                           f"{self._worker_traceback or self.status.worker_error}")
        self.link.finish()

    def finish(self) -> None:
        """End the flight: land or RTL (the link's end action, or what was asked before,
        e.g. by the scan watchdog) and stop thinking."""
        self.link.finish()
        self.close()

    def close(self) -> None:
        """Stop the perception and planning thread (background mode) and the odometry."""
        self._stop.set()
        for thread in (self._worker, self._registering):
            if thread is not None and thread is not threading.current_thread():
                thread.join(timeout=5.0)
        if self._planner is not None:
            self._planner.shutdown(wait=False, cancel_futures=True)
        self.odometry.close()

    @property
    def position(self) -> np.ndarray:
        """Estimated body position, world frame (m)."""
        return self._pose[:3, 3].copy()

    @property
    def plan(self) -> Plan | None:
        """The plan being flown."""
        return self._plan

    # ------------------------------------------------------------ perception
    def _map(self, scan: Scan, res: OdometryResult) -> None:
        """A registered scan into the log and, if accepted, the pose and the map."""
        if self.log is not None:
            self.log.scan(scan, res)
        if not res.ok:
            if self.log is not None:
                self.log.event(scan.stamp_ns, "warning", f"odometry rejected a scan: {res.reason}")
            return
        if self.autopilot_poses is None:  # else the pose is the autopilot's, every tick
            self._pose = body_pose_from_sensor(res.pose_world, self.T_body_sensor)
            self.autopilot_frame.observe(res.stamp_ns, self._pose[:3, 3])
        limit = ray_limits(res.origin_world, res.points_world, self.mission.map.axis_range)
        self.map.integrate(res.origin_world, res.points_world, self.mission.sensor.range, limit)
        self.status.position = self.position
        self.status.yaw_deg = math.degrees(yaw_of(self._pose))

    def _track_distance(self) -> None:
        p = np.asarray(self.link.state.position, dtype=float)
        if self._last_truthful is not None and not self.link.state.landed:
            self.status.path_length += float(np.linalg.norm(p - self._last_truthful))
        self._last_truthful = p

    # ------------------------------------------------------------------ comms
    def _exchange(self, now: int) -> None:
        st, comms = self.status, self.comms
        comms.set_status(agent_status(self.position, self.link.state.velocity, st.yaw_deg,
                                      st.phase, st.target, st.exploring_done))
        for m in comms.poll():
            if m.kind in (PeerKind.LOST, PeerKind.BACK, PeerKind.JOINED) and self.log:
                self.log.event(now, "info", f"peer uav{m.sender}: {m.kind.name.lower()}")
        self._peer_positions = np.array(
            [p.position for p in peers_of(comms) if p.alive], dtype=float).reshape(-1, 3)
        if self.log is not None and now >= self._next_comms_log:
            self._next_comms_log = now + COMMS_LOG_PERIOD_NS
            self.log.comms(now, comms.log_records())

    # --------------------------------------------------------------- planning
    def _snapshot(self, now: int) -> Snapshot:
        frontiers, directions = self.frontiers.update()
        position = self.position
        return Snapshot(stamp_ns=now, position=position, frontiers=frontiers.copy(),
                        directions=directions.copy(), bounds=self.bounds,
                        crop=planning_crop(self.map, self.bounds, position, self.clearance),
                        velocity=np.asarray(self.link.state.velocity, dtype=float).copy(),
                        peers=peers_of(self.comms), peer_viewpoints=peer_viewpoints_of(self.comms))

    def _adopt(self, plan: Plan) -> None:
        self._plan = plan
        st = self.status
        st.plans += 1
        st.plan_latency_ms.append(plan.latency_ms)
        if plan.priorities is not None:
            st.fp_latency_ms.append(plan.priorities.latency_ms)
        st.n_frontiers = len(plan.frontiers)
        st.n_viewpoints = 0 if plan.viewpoints is None else len(plan.viewpoints.positions)
        st.target = plan.target
        if self.log is not None:
            self.log.plan(self.clock.now_ns(), plan)
        if self.comms is not None and plan.viewpoints is not None:
            self.comms.send_target(plan.target, plan.target_yaw_deg)
            v = plan.viewpoints
            self.comms.send_viewpoints(ViewpointSet(positions=v.positions, yaws=v.yaws,
                                                    gains=plan.gains,
                                                    source=np.full(len(v.positions), self.id)))
        if plan.target is None or plan.path is None:
            self._trajectory = None
            if self._no_target_since is None:
                self._no_target_since = plan.stamp_ns
            idle_s = (plan.stamp_ns - self._no_target_since) / NS_PER_S
            st.exploring_done = idle_s >= NO_TARGET_DONE_S
            return
        self._no_target_since = None
        st.exploring_done = False
        now = self.clock.now_ns()
        if self._keep_flying(plan, now):
            plan.path = self._flying_path
            return
        last = self.limiter.last
        start_v = None if last is None else np.asarray(last.velocity)
        path = plan.path.copy()
        path[0] = self.position  # the drone moved while the plan was computed
        braked = braking_run_first(path, start_v, self.mission.limits.a_max, self.map,
                                   self.hard_clearance, self.mission.limits.fly_unknown)
        if braked is None and self._trajectory is not None and not self._trajectory.done(now):
            return  # braking straight on would hit an obstacle: fly on what is flown
        path = path if braked is None else braked
        self._trajectory = self._along(path, now, plan.target_yaw_deg, start_v)
        self._flying_path = path
        self._flying_target = plan.target.copy()

    def _along(self, path: np.ndarray, now: int, end_yaw_deg: float | None,
               start_v: np.ndarray | None) -> Trajectory:  # yaw: limits.yaw_mode
        return Trajectory.along(path, start_time_ns=now, limits=self.mission.limits,
                                start_yaw_deg=self.status.yaw_deg, end_yaw_deg=end_yaw_deg,
                                start_velocity=start_v, look_ahead_s=self._look_ahead_s)

    def _guard(self, now: int) -> None:
        """``limits.fly_unknown``: planned through unknown space, flown only into seen space:
        unseen space (or an obstacle) ahead -> stop short of it facing it, replan soon
        (:func:`~fp_flight.control.look_ahead.guard_stop`)."""
        if self._trajectory is None or self._trajectory.done(now) or self.watchdog.holding:
            return
        v = np.asarray(self.limiter.last.velocity if self.limiter.last else np.zeros(3), float)
        cut = guard_stop(self.map, self._flying_path, self.position, v,
                         self.mission.limits.a_max, self.mission.team.drone_radius,
                         self.hard_clearance)
        if cut is not None:
            self.guard_stops += 1
            self._trajectory = self._along(cut[0], now, cut[1], v)
            self._flying_path, self._flying_target = cut[0], np.full(3, np.inf)  # never kept
            self._next_plan_ns = min(self._next_plan_ns, now + NS_PER_S // 2)  # soon

    def _keep_flying(self, plan: Plan, now: int) -> bool:
        """Keep the trajectory being flown when the plan keeps its target and the rest of
        the path is still clear: replanning every round from a moving drone only adds
        kinks, and with them overshoot towards obstacles."""
        if self._trajectory is None or self._trajectory.done(now):
            return False
        if np.linalg.norm(plan.target - self._flying_target) > SAME_TARGET_RADIUS:
            return False
        ahead = remaining_path(self._flying_path, self.position)
        return not path_blocked(self.map, ahead, self.clearance,
                                allow_unknown=self.mission.limits.fly_unknown)

    # ---------------------------------------------------------------- control
    def _control(self, now: int) -> None:
        if self.watchdog.holding:  # no valid scans: brake and hold, streaming on
            self._send(self._hold_setpoint(now))
            return
        plan = self._plan
        if plan is not None and plan.target is not None and plan.path is not None:
            # the path ends at the target, or as close to it as the inflated map allows
            arrived = np.linalg.norm(self.position - plan.path[-1]) < REACHED_TOLERANCE
            if arrived and not any(np.array_equal(plan.target, v) for v in self.visited):
                self.visited = np.vstack([self.visited, plan.target])
                self._next_plan_ns = now  # choose the next target right away
        if self._trajectory is not None:
            sp = self._trajectory.sample(now)
        else:
            sp = Setpoint(t_ns=now, position=self.position, velocity=np.zeros(3),
                          yaw_deg=self.status.yaw_deg)
        near = self._peer_positions  # replaced whole by the exchange, never mutated
        if len(near):  # keep limits.min_separation from peers: push the setpoint away
            dv = separation_velocity(self.position, sp.velocity, near,
                                     self.mission.limits.min_separation)
            if np.any(dv):
                pushed = safe_separation(sp, dv, self.position, self._crop,
                                         self.hard_clearance, self.mission.limits.a_max,
                                         self.mission.limits.fly_unknown)
                if pushed is None:
                    self.status.separation_held += 1
                sp = sp if pushed is None else pushed
        self._send(self.autopilot_frame.to_autopilot(sp))

    def _send(self, sp: Setpoint) -> None:
        """Limit a setpoint (autopilot frame), note the commanded extremes, send, log."""
        previous = self.limiter.last
        out = self.limiter.apply(sp)
        v = np.asarray(out.velocity, dtype=float)
        self.status.max_speed_cmd = max(self.status.max_speed_cmd, float(np.linalg.norm(v)))
        if previous is not None and out.t_ns > previous.t_ns:
            dt = (out.t_ns - previous.t_ns) / NS_PER_S
            acc = float(np.linalg.norm(v - np.asarray(previous.velocity)) / dt)
            self.status.max_accel_cmd = max(self.status.max_accel_cmd, acc)
        self.link.send_setpoint(out)
        if self.log is not None:
            self.log.setpoint(out)
