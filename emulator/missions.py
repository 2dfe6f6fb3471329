"""Mission harness: a world, N emulated autopilots and N fp_flight agents.

The only module that joins ``emulator`` and ``fp_flight`` (through fp_flight's public
API). Lockstep by default: one process steps the whole fleet on a simulated clock at the
setpoint rate, every agent talks real MAVLink bytes to its autopilot through an in-memory
pipe, and the same seed gives the same summary numbers. ``--realtime`` runs every agent as
a separate ``fp-flight fly`` process against ``fp-emulator serve``-style sockets.

Outputs ``DIR/<name>.mcap`` and ``DIR/<name>.summary.json``; the exit code is 0 when the
success criterion held, 1 when it did not, 2 for bad input.
"""

from __future__ import annotations

import json
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from emulator.autopilot import Vehicle, VehicleConfig
from emulator.clock import SimClock
from emulator.errors import UsageError
from emulator.radio import RadioModel, RadioRelay
from emulator.sensors import Lidar, LidarConfig
from emulator.world import GroundTruth, World, WorldError, make_world
from fp_flight.agent import Agent, pose_matrix
from fp_flight.comms import comms_for_mission
from fp_flight.logging import LogWriter, mission_message, run_metadata, topics, yaw_quat
from fp_flight.mission import Mission, StartPose, load_mission
from fp_flight.perception import UNKNOWN
from fp_flight.perception.scan import Scan
from fp_flight.perception.scan_source import QueueScanSource
from fp_flight.vehicle import LinkConfig, PipeTransport, VehicleLink

NS = 1_000_000_000
EPOCH_UNIX_S = 1.8e9
"""The emulated autopilots' wall clock at mission start (SYSTEM_TIME, signing): pinned so
lockstep runs are byte-for-byte repeatable."""


@dataclass
class MissionSummary:
    """What a run achieved; written as ``<name>.summary.json``."""

    mission: str
    seed: int
    success: bool
    reason: str
    sim_time_s: float
    wall_time_s: float
    speed_x: float
    coverage: float
    time_to_target_s: float | None
    coverage_curve: list[tuple[float, float]] = field(default_factory=list)
    path_length_m: list[float] = field(default_factory=list)
    max_speed_cmd: float = 0.0
    max_accel_cmd: float = 0.0
    collisions: int = 0
    fp_latency_ms_median: float | None = None
    fp_latency_ms_p95: float | None = None
    log: str = ""


def build_world(mission: Mission) -> World:
    """The emulator world the mission names."""
    w = mission.world
    return make_world(
        kind=w.kind, density=w.density, size=w.size, seed=w.seed + mission.seed,
        branches=w.branches, mesh=w.mesh, bounds=w.bounds(),
    )


def with_clear_starts(mission: Mission, world: World) -> Mission:
    """The mission with explicit start poses: the given ones, or the default line moved
    clear of the world's obstacles (a seeded forest may stand a trunk on the default)."""
    if mission.team.starts is not None:
        return mission
    t = mission.team
    xyz = world.clear_starts(t.count, spacing=t.spacing, near=(1.0, 1.0),
                             radius=t.drone_radius + mission.limits.safety_margin)
    starts = [StartPose(x=float(x), y=float(y), z=float(z), yaw=float(np.degrees(yaw)))
              for x, y, z, yaw in xyz]
    return mission.model_copy(update={"team": t.model_copy(update={"starts": starts})})


def _battery_params(mission: Mission) -> dict[str, float]:
    """A pack that outlasts the mission's time limit by half (the emulator drains it at
    hover current): exploration time, not battery size, is what missions measure."""
    mah = max(5000.0, 18.0 * mission.success.time_limit * 1.5 / 3.6)
    key = "BAT1_CAPACITY" if mission.team.flavor == "px4" else "BATT_CAPACITY"
    return {key: float(round(mah))}


class _Drone:
    """One emulated vehicle, its LiDAR and its agent, joined by real MAVLink bytes."""

    def __init__(self, mission: Mission, i: int, world: World, clock: SimClock,
                 log: LogWriter) -> None:
        start = mission.team.start_poses()[i]
        self.id = i
        self.vehicle = Vehicle(
            VehicleConfig(flavor=mission.team.flavor, system_id=i + 1,
                          home_enu=(start.x, start.y, start.z), home_yaw_deg=start.yaw,
                          seed=mission.seed * 100 + i, params=_battery_params(mission),
                          epoch_unix_s=EPOCH_UNIX_S),
            clock,
        )
        radius = mission.team.drone_radius
        self.vehicle.set_collision_check(lambda p: bool(world.collides(p, radius)))
        ours, self.pipe = PipeTransport.pair()
        s = mission.sensor
        self.lidar = Lidar(
            LidarConfig(points=s.points, rate=s.rate, range=s.range, min_range=s.min_range,
                        fov_v=(s.fov_v_min, s.fov_v_max), mount_pitch_deg=s.mount_pitch,
                        axis_range=s.axis_range, noise=s.noise, dropout=s.dropout,
                        no_return=s.no_return,
                        seed=mission.seed * 1000 + i),
            world.scene,
        )
        self.scans = QueueScanSource()
        lim = mission.limits
        link = VehicleLink(ours, clock, LinkConfig(
            start_enu=(start.x, start.y, start.z), start_yaw_deg=start.yaw,
            takeoff_altitude=mission.team.takeoff_altitude,
            speed_limits=(lim.v_max, lim.a_max, lim.vz_max)))
        self.agent = Agent(mission, i, link, self.scans, clock, log)
        self.scan_start_pose = self.sensor_pose()
        self.scan_start_ns = 0

    def sensor_pose(self) -> np.ndarray:
        """World-from-sensor pose of the LiDAR, from the vehicle's true state."""
        t = self.vehicle.truth
        return self.lidar.sensor_pose(pose_matrix(np.asarray(t.position_enu), t.yaw_deg))

    def pump(self) -> None:
        """Carry MAVLink bytes both ways between the autopilot and the agent's link."""
        data = self.pipe.recv()
        if data:
            self.vehicle.receive(data)
        out = self.vehicle.outgoing()
        if out:
            self.pipe.send(out)

    def scan(self, now_ns: int) -> Scan:
        """The sweep that ran from the previous scan time to ``now_ns``."""
        end_pose = self.sensor_pose()
        points, times = self.lidar.scan(self.scan_start_pose, end_pose)
        scan = Scan(self.scan_start_ns, points, times, sensor_id=self.id)
        self.scan_start_pose, self.scan_start_ns = end_pose, now_ns
        return scan


class Lockstep:
    """A mission stepped on a simulated clock: world, vehicles, LiDARs and agents.

    ``step()`` advances one control tick (1 / setpoint rate) and returns why the mission
    ended, or None; tests may reach into ``drones`` between steps (a pilot's mode change,
    a cut link). ``close()`` writes the log and returns the :class:`MissionSummary`.
    ``threads`` > 1 steps the drones of a tick (scan, agent, MAVLink pump) on a thread pool:
    each touches only its own vehicle, LiDAR, agent and sockets, and the radio relay runs
    after them all, so the results do not depend on it; the numba, Open3D, KISS-ICP and
    zstd work releases the GIL (4 drones: 1.4-1.5x on 2 cores).
    """

    def __init__(self, mission: Mission, out_dir: Path, progress: bool = False,
                 mission_text: str = "", threads: int = 1) -> None:
        out_dir.mkdir(parents=True, exist_ok=True)
        self._pool = ThreadPoolExecutor(threads, "lockstep") if threads > 1 else None
        self.world = build_world(mission)
        self.mission = mission = with_clear_starts(mission, self.world)
        self.out_dir = out_dir
        self.log_path = out_dir / f"{mission.name}.mcap"
        self.truth = self.world.ground_truth(mission.map.voxel)
        self.clock = SimClock()
        self.log = LogWriter(self.log_path,
                             metadata=run_metadata(mission, mission_text, mode="lockstep"))
        self.log.message(topics.MISSION, 0, mission_message(mission))
        self.drones = [_Drone(mission, i, self.world, self.clock, self.log)
                       for i in range(mission.team.count)]
        self.relay = self._radio() if len(self.drones) > 1 else None
        self.dt_ns = int(NS / mission.limits.setpoint_rate)
        self.scan_ns = int(NS / mission.sensor.rate)
        self.limit_ns = int(mission.success.time_limit * NS)
        self._next_scan, self._next_truth = self.scan_ns, 0
        self.curve: list[tuple[float, float]] = []
        self.coverage = 0.0
        self.t_target: float | None = None
        self.reason = "time limit"
        self.linked = [True] * len(self.drones)
        self.active = list(self.drones)
        self._bar = _Progress(mission, progress)
        self._wall0 = time.perf_counter()

    def _radio(self) -> RadioRelay:
        """Real UDP links between the agents, through a relay that applies the mission's
        radio model (range, loss, latency, bandwidth) to the true positions."""
        r = self.mission.radio
        relay = RadioRelay(range(len(self.drones)), RadioModel.of(
            r.range, r.loss, r.latency, r.bandwidth, seed=self.mission.seed))
        for d in self.drones:
            comms = comms_for_mission(self.mission, d.id, ("127.0.0.1", 0),
                                      relay.peers_of(d.id), self.clock, d.agent.map)
            relay.set_endpoint(d.id, comms.address)
            d.agent.attach_comms(comms)
        return relay

    def kill(self, i: int) -> None:
        """Drone ``i`` drops out (power loss): its vehicle, LiDAR, agent and radio stop; the
        rest of the team must notice and cover its area. Its map counts no more."""
        d = self.drones[i]
        if d in self.active:
            self.active.remove(d)
            if d.agent.comms is not None:
                d.agent.comms.close()
            self.log.text(self.clock.now_ns(), "warning", "harness", f"uav{i} killed", drone=i)

    def step(self) -> str | None:
        """One control tick of the whole fleet; the reason the mission ended, or None."""
        if self.clock.now_ns() >= self.limit_ns:
            return "time limit"
        self.clock.advance(self.dt_ns)
        now = self.clock.now_ns()
        for d in self.active:
            d.vehicle.step(self.dt_ns / NS)
            if self.linked[d.id]:
                d.pump()
        scan = now >= self._next_scan
        if scan:
            self._next_scan += self.scan_ns

        def tick(d: _Drone) -> None:  # touches only drone d: the order cannot matter
            if scan:
                d.scans.push(d.scan(now))
            d.agent.step()
            if self.linked[d.id]:
                d.pump()

        if self._pool is None:
            for d in self.active:
                tick(d)
        else:
            for f in [self._pool.submit(tick, d) for d in self.active]:
                f.result()
        if self.relay is not None:
            self.relay.step(now, {d.id: d.vehicle.truth.position_enu for d in self.active})
        if now < self._next_truth:
            return None
        self._next_truth += NS
        self.coverage = _log_truth(self.log, now, self.active, self.truth)
        self.curve.append((now / NS, self.coverage))
        self._bar.update(now, self.coverage)
        if self.coverage >= self.mission.success.coverage:
            self.t_target = now / NS
            return "coverage reached"
        if any(d.vehicle.truth.crashed for d in self.drones):
            return "collision"
        if not self.active:
            return "no drone left"
        if all(d.agent.status.exploring_done for d in self.active):
            return "nothing reachable left to explore"
        return None

    def run(self) -> MissionSummary:
        """Step until the mission ends, then close."""
        try:
            while (reason := self.step()) is None:
                pass
            self.reason = reason
        finally:
            summary = self.close()
        return summary

    def close(self) -> MissionSummary:
        """Close the log, write ``<name>.summary.json`` and return the summary."""
        self._bar.close()
        if self._pool is not None:
            self._pool.shutdown()
        if self.relay is not None:
            for d in self.drones:
                d.agent.comms.close()
            self.relay.close()
        self.log.close()
        summary = _summarise(self.mission, self.drones, self.clock.now_ns() / NS,
                             time.perf_counter() - self._wall0, self.coverage, self.t_target,
                             self.reason, self.curve, self.log_path)
        path = self.out_dir / f"{self.mission.name}.summary.json"
        path.write_text(json.dumps(asdict(summary), indent=2))
        return summary


def run_mission(mission: Mission, out_dir: Path, progress: bool = True,
                mission_text: str = "", threads: int = 1) -> MissionSummary:
    """Run a mission in lockstep and write ``<name>.mcap`` and ``<name>.summary.json``."""
    return Lockstep(mission, out_dir, progress, mission_text, threads).run()


def _log_truth(log: LogWriter, now: int, drones: list[_Drone], truth: GroundTruth) -> float:
    """Log ground-truth poses, autopilot events and coverage; return the team's coverage.
    Coverage from each map's dense crop of its bounds (known = not UNKNOWN), aligned to the
    ground-truth grid: no per-voxel coordinates."""
    known = []
    for d in drones:
        for ev in d.vehicle.pop_events():
            level = "error" if ev.kind in ("crash", "failsafe", "error", "battery") else "info"
            log.text(ev.t_ns, level, f"autopilot{ev.system_id}", ev.text, drone=d.id)
        t = d.vehicle.truth
        log.pose(topics.truth_pose(d.id), now, t.position_enu,
                 yaw_quat(np.radians(t.yaw_deg)))
        m = d.agent.map
        corner, states = m.dense(*d.agent.bounds)
        known.append(truth.aligned(states != UNKNOWN, np.round(corner / m.voxel)))
    per = [truth.coverage_of_mask(k) for k in known]
    team = truth.coverage_of_mask(np.logical_or.reduce(known)) if known else 0.0
    log.message(topics.TRUTH_COVERAGE, now, {"team": team, "per_drone": per})
    return team


def _summarise(mission: Mission, drones: list[_Drone], sim_s: float, wall_s: float,
               coverage: float, t_target: float | None, reason: str,
               curve: list[tuple[float, float]], log_path: Path) -> MissionSummary:
    crashed = sum(int(d.vehicle.truth.crashed) for d in drones)
    fp_lat = [x for d in drones for x in d.agent.status.fp_latency_ms]
    return MissionSummary(
        mission=mission.name, seed=mission.seed,
        success=t_target is not None and crashed == 0,
        reason=reason, sim_time_s=sim_s, wall_time_s=wall_s,
        speed_x=sim_s / max(wall_s, 1e-9), coverage=coverage,
        time_to_target_s=t_target, coverage_curve=curve,
        path_length_m=[d.agent.status.path_length for d in drones],
        max_speed_cmd=max(d.agent.status.max_speed_cmd for d in drones),
        max_accel_cmd=max(d.agent.status.max_accel_cmd for d in drones),
        collisions=crashed,
        fp_latency_ms_median=float(np.median(fp_lat)) if fp_lat else None,
        fp_latency_ms_p95=float(np.percentile(fp_lat, 95)) if fp_lat else None,
        log=str(log_path),
    )


class _Progress:
    """A progress bar in simulated seconds with coverage and speed vs real time."""

    def __init__(self, mission: Mission, enabled: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=round(mission.success.time_limit), unit="sim s",
                        disable=not enabled, file=sys.stderr, dynamic_ncols=True,
                        bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.0f}/{total} sim s "
                                   "[{elapsed}] {postfix}")
        self.bar.set_description_str(mission.name)
        self.wall0 = time.perf_counter()

    def update(self, now_ns: int, coverage: float) -> None:
        t = now_ns / NS
        self.bar.n = round(t)
        speed = t / max(time.perf_counter() - self.wall0, 1e-9)
        self.bar.set_postfix_str(f"coverage {coverage * 100:.1f}%, {speed:.1f}x real time")

    def close(self) -> None:
        self.bar.close()


def print_summary(s: MissionSummary) -> None:
    """One screen for a human at the end of a run."""
    tt = f"{s.time_to_target_s:.1f} s" if s.time_to_target_s is not None else "not reached"
    lat = (f"{s.fp_latency_ms_median:.1f} / {s.fp_latency_ms_p95:.1f} ms"
           if s.fp_latency_ms_median is not None else "n/a")
    lines = [
        f"mission   {s.mission} (seed {s.seed})",
        f"result    {'SUCCESS' if s.success else 'FAILED'}: {s.reason}",
        f"coverage  {s.coverage * 100:.1f} %   time to target: {tt}",
        f"time      {s.sim_time_s:.1f} sim s in {s.wall_time_s:.1f} wall s ({s.speed_x:.1f}x)",
        f"path      {', '.join(f'{p:.1f} m' for p in s.path_length_m)}",
        f"limits    max commanded speed {s.max_speed_cmd:.2f} m/s, collisions {s.collisions}",
        f"FP        latency median / p95 {lat}",
        f"log       {s.log}",
    ]
    print("\n".join(lines))


def run_cli(args) -> int:
    """``fp-emulator run``: load, run, summarise; exit 0/1 (2 comes from MissionError)."""
    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    mission = load_mission(args.mission, overrides)
    text = Path(args.mission).read_text(encoding="utf-8")
    try:
        if args.realtime:
            from emulator.realtime import run_realtime

            summary = run_realtime(mission, Path(args.out), progress=not args.quiet)
        else:
            if args.threads is not None and args.threads < 1:
                raise UsageError("--threads: must be >= 1")
            threads = args.threads or min(os.cpu_count() or 1, mission.team.count)
            summary = run_mission(mission, Path(args.out), progress=not args.quiet,
                                  mission_text=text, threads=threads)
    except WorldError as err:
        raise UsageError(f"{args.mission}: world: {err}") from None
    print_summary(summary)
    return 0 if summary.success else 1


__all__ = ["Lockstep", "MissionSummary", "build_world", "print_summary", "run_cli", "run_mission",
           "with_clear_starts"]

