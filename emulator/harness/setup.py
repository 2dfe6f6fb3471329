"""One mission, as emulator objects: the world, the homes, the sensor, the autopilots.

:func:`setup_mission` is the one place a mission becomes an emulator: the lockstep
harness, the real-time harness and ``fp-emulator serve --mission`` all start from it, so
the sensor that flies is the sensor the agent's model assumes (the mission's ``sensor``
table, every field), and the autopilots carry the same battery and seeds everywhere.

Frames and units: world ENU metres; yaw in degrees (ENU, 0 = east, CCW), as in the
mission file.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, replace

import numpy as np

from emulator.autopilot.config import VehicleConfig
from emulator.autopilot.flavors import rules_for
from emulator.lidar_service import Home, SensorConfig, WorldSetup, mesh_bounds
from emulator.sensors import DepthConfig, LidarConfig
from emulator.sensors.stream import SCAN_PORT_BASE
from emulator.world import World, make_world
from fp_flight.mission import Mission, MissionError, StartPose, load_mission
from fp_flight.vehicle.signing import load_signing_key

EPOCH_UNIX_S = 1.8e9
"""The emulated autopilots' wall clock at mission start (SYSTEM_TIME, signing) in lockstep
runs: pinned so they are byte-for-byte repeatable."""


@dataclass(frozen=True)
class MissionSetup:
    """A mission and its emulator: ``mission`` with explicit start poses (what the agents
    fly), ``emulator`` the world, homes, sensor, battery and scan ports of its vehicles."""

    mission: Mission
    emulator: WorldSetup

    @property
    def world(self) -> World:
        """The emulator's world (obstacles, collision checks, ground truth)."""
        return self.emulator.world

    def vehicle_configs(self, epoch_unix_s: float | None = None) -> list[VehicleConfig]:
        """The team's autopilots (the mission's flavour), homed at their starts, without
        GPS and requiring the signing key as the mission's ``[autopilot]`` says."""
        ap = self.mission.autopilot
        key = load_signing_key(ap.signing_key_file)[0] if ap.signing_key_file else None
        return [replace(c, gps=ap.gps, signing_key=key) for c in self.emulator.vehicle_configs(
            self.mission.team.flavor, epoch_unix_s=epoch_unix_s)]


def setup_mission(mission: Mission, scan_base_port: int = SCAN_PORT_BASE,
                  clear_starts: bool = True) -> MissionSetup:
    """The emulator of ``mission``; drone i's scans go to 127.0.0.1:scan_base_port+i (in
    real time). ``clear_starts``: without ``team.starts``, move the default start line
    clear of the world's obstacles (the returned mission names the poses); off for
    ``serve --mission``, whose agents read the mission file as written. Raises WorldError
    for an unusable world."""
    world = build_world(mission)
    if clear_starts:
        mission = with_clear_starts(mission, world)
    homes = [Home(p.x, p.y, p.z, p.yaw) for p in mission.team.start_poses()]
    return MissionSetup(mission, WorldSetup(
        world=world, starts=homes, sensor=sensor_config(mission),
        drone_radius=mission.team.drone_radius, params=battery_params(mission),
        vehicle_seed=mission.seed * 100, scan_base_port=scan_base_port))


def build_world(mission: Mission) -> World:
    """The emulator world the mission names."""
    w = mission.world
    return make_world(
        kind=w.kind, density=w.density, size=w.size, seed=w.seed + mission.seed,
        branches=w.branches, mesh=w.mesh, bounds=w.bounds(), hall_axis=w.hall_axis,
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


def battery_params(mission: Mission) -> dict[str, float]:
    """A pack that outlasts the mission's time limit by half (the emulator drains it at
    hover current, 18 A): exploration time, not battery size, is what missions measure.
    Keyed by the flavour's capacity parameter (mAh)."""
    mah = max(5000.0, 18.0 * mission.success.time_limit * 1.5 / 3.6)
    return {rules_for(mission.team.flavor).battery_capacity_param: float(round(mah))}


def sensor_config(mission: Mission) -> SensorConfig:
    """The emulated sensor of ``mission.sensor`` (drone 0's seed; drone i adds i).

    ``lidar``: every field of the table. ``depth``: a pinhole camera ``width`` x ``height``
    px, ``fov_h`` wide, ``fov_v_max - fov_v_min`` high with its optical axis at their mean
    elevation in the sensor frame (pitched ``mount_pitch`` nose down on the body, as the
    LiDAR), ``range``, ``min_range``, ``rate``, ``noise``, ``dropout``, ``no_return``;
    ``points`` and ``axis_range`` are LiDAR-only."""
    s = mission.sensor
    seed = mission.seed * 1000
    if s.model == "lidar":
        return LidarConfig(points=s.points, rate=s.rate, range=s.range, min_range=s.min_range,
                           fov_v=(s.fov_v_min, s.fov_v_max), fov_h=s.fov_h,
                           mount_pitch_deg=s.mount_pitch, axis_range=s.axis_range,
                           noise=s.noise, dropout=s.dropout, no_return=s.no_return, seed=seed)
    return DepthConfig(width=s.width, height=s.height, fov_h=s.fov_h,
                       fov_v=s.fov_v_max - s.fov_v_min,
                       rate=s.rate, range=s.range, min_range=s.min_range, noise=s.noise,
                       dropout=s.dropout, mount_pitch_deg=s.mount_pitch,
                       elevation_deg=(s.fov_v_min + s.fov_v_max) / 2.0,
                       no_return=s.no_return, seed=seed)


def mission_world_setup(path: str, args: argparse.Namespace) -> WorldSetup:
    """``fp-emulator serve --mission M.toml [--forest D | --world MESH]``: the mission's
    world, starts (as written) and sensor. Sets ``args.vehicles`` and ``args.flavor`` from
    the team (MissionError if ``--vehicles`` disagrees with it)."""
    overrides: list[str] = []
    if args.forest:
        overrides += ["world.kind=forest", f"world.density={args.forest}"]
    if args.world:
        overrides += ["world.kind=mesh", f"world.mesh={json.dumps(str(args.world))}"]
        if load_mission(path).world.bounds_min is None:  # explore the mesh's bounding box
            lo, hi = mesh_bounds(args.world)
            overrides += [f"world.bounds_min={list(lo)}", f"world.bounds_max={list(hi)}"]
    mission = load_mission(path, overrides)
    if args.vehicles is not None and args.vehicles != mission.team.count:
        raise MissionError(f"--vehicles {args.vehicles}: {path} has team.count = "
                           f"{mission.team.count}")
    args.vehicles = mission.team.count
    args.flavor = args.flavor or mission.team.flavor
    args.no_gps = getattr(args, "no_gps", False) or not mission.autopilot.gps
    return setup_mission(mission, args.scan_base_port, clear_starts=False).emulator


__all__ = ["EPOCH_UNIX_S", "MissionSetup", "battery_params", "build_world",
           "mission_world_setup", "sensor_config", "setup_mission", "with_clear_starts"]
