"""A world and LiDARs for served vehicles: scans over UDP, collisions crash.

``fp-emulator serve --forest sparse | --world FILE | --mission M.toml`` (see
:mod:`emulator.serve_cli`) attaches a :class:`LidarService` to the server's fleet (its
per-step callback hook). Every vehicle's
LiDAR is cast from the vehicle's true pose at the sensor rate, on the emulator clock (so
``--speedup`` speeds scans up too), and each sweep goes as UDP datagrams (wire format in
``emulator/sensors/stream.py``) to ``scan_host:scan_base_port + i`` (default
127.0.0.1:7400 + i, where ``fp-flight fly --lidar udp://127.0.0.1:7400`` listens). A
vehicle that touches an obstacle (sphere of the drone radius) while airborne crashes:
STATUSTEXT, event, disarm.

Frames: world ENU metres; a sweep's points are in the sensor frame at each point's time,
stamped with the emulator time of the sweep start (ns since the server started).

This module does not read mission files (that needs ``fp_flight``); ``--mission`` is
resolved by ``emulator.realtime.mission_world_setup``, the mission harness side.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import open3d as o3d

from emulator.autopilot.config import Flavor, VehicleConfig
from emulator.autopilot.fleet import Fleet
from emulator.autopilot.vehicle import Vehicle
from emulator.sensors import Lidar, LidarConfig, ScanSender, pose_matrix
from emulator.sensors.poses import interpolate_rays
from emulator.sensors.stream import SCAN_PORT_BASE
from emulator.world import World, WorldError, load_mesh_world, make_world

NS = 1_000_000_000
DEFAULT_FOREST_SIZE = (50.0, 50.0)
"""Forest size (m) of ``serve --forest`` without a mission: the paper's 50 m x 50 m."""
DEFAULT_START_NEAR = (1.0, 1.0)
DEFAULT_START_SPACING = 2.0
"""Without a mission, drone i starts near (1, 1 + 2 i), like a mission's default team."""

ScanObserver = Callable[[int, int, np.ndarray, np.ndarray], None]
"""``observer(drone, stamp_ns, origins_world (N, 3), points_world (N, 3))`` per sweep:
where each ray started and where its return (or no-return point) lies, world ENU m."""


@dataclass(frozen=True)
class StartPose:
    """A vehicle's home: world ENU position (m) and yaw (deg, ENU, 0 = east, CCW)."""

    x: float
    y: float
    z: float = 0.0
    yaw_deg: float = 0.0


@dataclass(frozen=True)
class WorldSetup:
    """What ``serve`` needs beyond the autopilots: the world, where each drone starts,
    its LiDAR (``lidar.seed`` + i seeds drone i's), its collision radius (m), parameter
    overrides for every vehicle, and where its scans go."""

    world: World
    starts: list[StartPose]
    lidar: LidarConfig = field(default_factory=lambda: LidarConfig(no_return=True))
    drone_radius: float = 0.25
    params: dict[str, float] = field(default_factory=dict)
    vehicle_seed: int = 0
    scan_host: str = "127.0.0.1"
    scan_base_port: int = SCAN_PORT_BASE
    max_datagram: int = 60_000

    def scan_port(self, i: int) -> int:
        """UDP port drone ``i``'s scans go to."""
        return self.scan_base_port + i

    def vehicle_configs(self, flavor: Flavor, signing_key: bytes | str | None = None
                        ) -> list[VehicleConfig]:
        """One autopilot per start (system ids 1..N), homed at its start pose."""
        return [VehicleConfig(flavor=flavor, system_id=i + 1, home_enu=(s.x, s.y, s.z),
                              home_yaw_deg=s.yaw_deg, seed=self.vehicle_seed + i,
                              signing_key=signing_key, params=dict(self.params))
                for i, s in enumerate(self.starts)]


def body_pose(vehicle: Vehicle) -> np.ndarray:
    """World-from-body 4x4 of a vehicle's true state (a point mass with yaw: level)."""
    t = vehicle.truth
    x, y, z = (float(c) for c in t.position_enu)
    return pose_matrix(x, y, z, yaw=math.radians(t.yaw_deg))


class LidarService:
    """Fleet step callback: one sweep per vehicle every sensor period (vehicles staggered
    across the period), sent over UDP; ``sweeps`` counts them.

    ``observers`` receive every sweep in the world frame (e.g. ground-truth coverage).
    Errors in a sweep are counted in ``errors`` (the serve loop never raises).
    """

    def __init__(self, setup: WorldSetup, vehicles: list[Vehicle], clock,
                 observers: list[ScanObserver] | None = None) -> None:
        self.setup = setup
        self.vehicles = vehicles
        self.clock = clock
        self.observers = list(observers or [])
        self.lidars = [Lidar(replace(setup.lidar, seed=setup.lidar.seed + i), setup.world.scene)
                       for i in range(len(vehicles))]
        self.senders = [ScanSender((setup.scan_host, setup.scan_port(i)), drone=i,
                                   max_datagram=setup.max_datagram)
                        for i in range(len(vehicles))]
        self.period_ns = int(NS / setup.lidar.rate)
        now = clock.now_ns()
        n = len(vehicles)
        # vehicle i sweeps i/n of a period after vehicle 0, so the casts of a fleet spread
        # over the serve loop's ticks instead of all landing in one
        self._next_ns = [now + self.period_ns + i * self.period_ns // n for i in range(n)]
        self._start_ns = [now] * n
        self._start_pose = [lidar.sensor_pose(body_pose(v))
                            for lidar, v in zip(self.lidars, vehicles, strict=True)]
        self.sweeps = 0
        self.errors = 0
        self.last_error = ""

    def attach(self, fleet: Fleet) -> None:
        """Hook into ``fleet``: collision checks on every vehicle, sweeps after each step."""
        world, radius = self.setup.world, self.setup.drone_radius
        for v in self.vehicles:
            v.set_collision_check(lambda p: bool(world.collides(p, radius)))
        fleet.callbacks.append(self)

    def __call__(self, vehicles: list[Vehicle], t_ns: int) -> None:
        for i, v in enumerate(self.vehicles):
            if t_ns < self._next_ns[i]:
                continue
            # after a stalled loop: one sweep now (spanning the gap), no burst
            self._next_ns[i] = max(self._next_ns[i] + self.period_ns, t_ns)
            stamp, self._start_ns[i] = self._start_ns[i], t_ns
            try:
                self._sweep(i, v, stamp)
            except Exception as err:  # noqa: BLE001 - a bad sweep must not stop the server
                self.errors += 1
                self.last_error = f"uav{i}: {err!r}"
            self.sweeps += 1

    def _sweep(self, i: int, v: Vehicle, stamp_ns: int) -> None:
        lidar = self.lidars[i]
        start = self._start_pose[i]
        end = lidar.sensor_pose(body_pose(v))
        self._start_pose[i] = end
        points, times = lidar.scan(start, end)
        self.senders[i].send(points, times, stamp_ns)
        if self.observers:
            s = np.clip(times.astype(np.float64) * lidar.config.rate, 0.0, 1.0)
            origins, rotated = interpolate_rays(start, end, s, points)
            world_pts = origins + rotated
            for obs in self.observers:
                obs(i, stamp_ns, origins, world_pts)

    def close(self) -> None:
        for s in self.senders:
            s.close()


def cli_world_setup(args: argparse.Namespace) -> WorldSetup:
    """The world of ``serve --forest DENSITY`` or ``--world MESH`` without a mission:
    a 50 m forest (seed ``--seed``) or the mesh (bounds: its bounding box), default
    LiDAR, starts near (1, 1 + 2 i) moved clear of obstacles. Raises WorldError."""
    if args.world:
        world = load_mesh_world(args.world, mesh_bounds(args.world))
    else:
        world = make_world("forest", density=args.forest, size=DEFAULT_FOREST_SIZE,
                           seed=args.seed)
    xyz = world.clear_starts(args.vehicles, spacing=DEFAULT_START_SPACING,
                             near=DEFAULT_START_NEAR)
    starts = [StartPose(float(x), float(y), float(z)) for x, y, z, _ in xyz]
    return WorldSetup(world, starts, vehicle_seed=args.seed,
                      scan_base_port=args.scan_base_port)


def mesh_bounds(path: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Axis-aligned bounds (min, max corners, m) of a mesh file; WorldError if unusable."""
    if not Path(path).is_file():
        raise WorldError(f"{path}: no such mesh file")
    mesh = o3d.io.read_triangle_mesh(str(path))
    v = np.asarray(mesh.vertices)
    if len(v) == 0 or not np.all(np.isfinite(v)):
        raise WorldError(f"{path}: no usable vertices (not a mesh Open3D can read?)")
    lo, hi = v.min(axis=0), v.max(axis=0)
    hi = np.maximum(hi, lo + 0.1)  # a flat mesh still bounds a volume
    return tuple(float(c) for c in lo), tuple(float(c) for c in hi)


__all__ = ["LidarService", "ScanObserver", "StartPose", "WorldSetup", "body_pose",
           "cli_world_setup", "mesh_bounds"]
