"""Mission files: typed, validated configuration of one run (TOML).

A mission names the world, the team, the sensor, the flight limits, the planner, the
radio model, what to log and the success criterion. Every field has a default; unknown
fields are errors. All positions are in the world frame (ENU, metres, origin at the
mission origin, z up); angles in degrees; durations in seconds; rates in hertz. Every
number must be finite and within the physical range its field states (e.g. ``v_max``
<= 20 m/s, ``sensor.points`` <= 1,000,000): a value out of range is refused when the
mission loads, never found mid-flight.

    mission = load_mission("missions/default.toml", overrides=["team.count=3"])

Errors are raised as :class:`MissionError` with a one-line message that names the file
and the field, fit to print to a user.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from fp_flight.errors import BadInput

MAX_COORD = 10_000.0
"""Largest world coordinate (m) a mission may name."""
MAX_SEED = 2**31 - 1

Coord = Annotated[float, Field(ge=-MAX_COORD, le=MAX_COORD)]
"""A world coordinate, m."""
Vec3 = tuple[Coord, Coord, Coord]
Seed = Annotated[int, Field(ge=0, le=MAX_SEED)]


class MissionError(BadInput):
    """A mission file or override that cannot be used; the message is one line."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class WorldConfig(_Section):
    """The volume to explore.

    ``kind``: ``forest`` (generated from ``density`` and ``seed``), ``hall`` (18 x 36 x 3 m
    hall with a few obstacles, its 36 m side along ``hall_axis``) or ``mesh`` (any mesh
    Open3D reads, given in ``mesh``).
    ``bounds_min``/``bounds_max`` bound the exploration volume (world frame, metres);
    when omitted they follow from the world kind and ``size``.
    """

    kind: Literal["forest", "hall", "mesh"] = "forest"
    density: Literal["sparse", "mid", "dense", "multi"] = "sparse"
    size: tuple[Annotated[float, Field(gt=0, le=1000)], Annotated[float, Field(gt=0, le=1000)]] \
        = (50.0, 50.0)
    height: float = Field(2.0, gt=0, le=100, description="height of the exploration volume, m")
    floor: float = Field(0.5, ge=0, le=100, description="lowest altitude of the volume, m")
    mesh: str | None = None
    bounds_min: Vec3 | None = None
    bounds_max: Vec3 | None = None
    branches: bool = False
    hall_axis: Literal["x", "y"] = "y"
    seed: Seed = 0

    @model_validator(mode="after")
    def _check(self) -> WorldConfig:
        if self.kind == "mesh" and not self.mesh:
            raise ValueError("world.mesh is required when world.kind = 'mesh'")
        if self.kind == "mesh" and (self.bounds_min is None or self.bounds_max is None):
            raise ValueError("world.bounds_min and world.bounds_max are required for a mesh")
        if any(s <= 0 for s in self.size):
            raise ValueError("world.size must be positive")
        lo, hi = self.bounds()
        if any(a >= b for a, b in zip(lo, hi, strict=True)):
            raise ValueError("world.bounds_min must be below world.bounds_max on every axis")
        return self

    def bounds(self) -> tuple[Vec3, Vec3]:
        """Exploration volume (min corner, max corner), world frame, metres."""
        if self.bounds_min is not None and self.bounds_max is not None:
            return self.bounds_min, self.bounds_max
        if self.kind == "hall":
            long_x = self.hall_axis == "x"
            return (0.0, 0.0, 0.3), (36.0 if long_x else 18.0, 18.0 if long_x else 36.0, 2.7)
        sx, sy = self.size
        return (0.0, 0.0, self.floor), (sx, sy, self.floor + self.height)


class StartPose(_Section):
    """Start pose of one drone: position in the world frame (m) and yaw (deg, ENU, from +x)."""

    x: Coord
    y: Coord
    z: Coord = 0.0
    yaw: float = Field(0.0, ge=-360, le=360, description="deg")


class TeamConfig(_Section):
    """The drones. Without ``starts`` they stand 2 m apart along +y near the origin corner."""

    count: int = Field(1, ge=1, le=64)
    flavor: Literal["px4", "ardupilot"] = "px4"
    starts: list[StartPose] | None = None
    spacing: float = Field(2.0, gt=0, le=100, description="m")
    takeoff_altitude: float = Field(1.2, gt=0, le=100, description="m above the start")
    drone_radius: float = Field(0.25, gt=0, le=5, description="collision radius, m")

    @model_validator(mode="after")
    def _check(self) -> TeamConfig:
        if self.starts is not None and len(self.starts) != self.count:
            raise ValueError(
                f"team.starts has {len(self.starts)} poses but team.count is {self.count}"
            )
        return self

    def start_poses(self, origin: Vec3 = (1.0, 1.0, 0.0)) -> list[StartPose]:
        """The start pose of every drone (given, or the default line)."""
        if self.starts is not None:
            return list(self.starts)
        ox, oy, oz = origin
        return [StartPose(x=ox, y=oy + i * self.spacing, z=oz, yaw=0.0) for i in range(self.count)]


class SensorConfig(_Section):
    """The exploration sensor, as the emulator models it and the agent assumes it.

    ``lidar``: Livox Mid-360-like (360 deg horizontal, ``fov_v_min``..``fov_v_max``
    vertical, non-repetitive pattern), mounted pitched 30 deg nose down by default: the
    forward half sees the ground within range, which keeps the height observable for scan
    matching (upright at 1.5 m with a 10 m range it sees no ground and height drifts by
    metres; inverted, -52..+7, it sees mostly flat ground and drifts horizontally), and
    the backward half looks up through the whole exploration band.
    ``depth``: a pinhole depth camera ``width`` x ``height`` px, ``fov_h`` wide and
    ``fov_v_max - fov_v_min`` high (both below 180 deg), its optical axis at their mean
    elevation; ``points`` and ``axis_range`` are LiDAR-only (``no_return``: pixels
    without a return within range, as a depth image's zeros, carve free space too).
    ``range`` is the maximum range (m); ``axis_range`` optionally limits it per body axis
    (x, y, z), as the paper's flights did. ``mount_pitch`` tilts the sensor down (deg) so
    that the ground stays in view and height stays observable.
    """

    model: Literal["lidar", "depth"] = "lidar"
    range: float = Field(10.0, gt=0, le=300, description="m")
    min_range: float = Field(0.3, ge=0, le=100, description="m")
    axis_range: tuple[Annotated[float, Field(gt=0, le=300)], Annotated[float, Field(gt=0, le=300)],
                      Annotated[float, Field(gt=0, le=300)]] | None = None
    rate: float = Field(10.0, gt=0, le=100, description="Hz")
    points: int = Field(20_000, ge=100, le=1_000_000, description="per scan")
    fov_h: float = Field(360.0, gt=0, le=360, description="deg")
    fov_v_min: float = Field(-7.0, ge=-90, le=90, description="deg")
    fov_v_max: float = Field(52.0, ge=-90, le=90, description="deg")
    mount_pitch: float = Field(30.0, ge=-90, le=90, description="deg, nose down")
    width: int = Field(160, ge=8, le=4096, description="depth camera image width, px")
    height: int = Field(120, ge=8, le=4096, description="depth camera image height, px")
    noise: float = Field(0.02, ge=0, le=1, description="range noise std, m")
    dropout: float = Field(0.0, ge=0, lt=1)
    no_return: bool = Field(
        True, description="report rays without a return beyond range, so maps carve free "
        "space along them (as a driver that knows its firing pattern can)")

    @model_validator(mode="after")
    def _check(self) -> SensorConfig:
        if self.fov_v_min >= self.fov_v_max:
            raise ValueError("sensor.fov_v_min must be below sensor.fov_v_max")
        if self.min_range >= self.range:
            raise ValueError("sensor.min_range must be below sensor.range")
        if self.model == "depth" and not (self.fov_h < 180 and self.fov_v_max - self.fov_v_min
                                          < 180):
            raise ValueError("sensor.model = 'depth' is a pinhole camera: sensor.fov_h and "
                             "fov_v_max - fov_v_min must be below 180 deg")
        return self


class LimitsConfig(_Section):
    """Flight limits that every setpoint obeys (the paper's flights: 1 m/s, 1 m/s^2)."""

    v_max: float = Field(1.0, gt=0, le=20, description="m/s")
    a_max: float = Field(1.0, gt=0, le=20, description="m/s^2")
    vz_max: float = Field(0.5, gt=0, le=10, description="m/s")
    yaw_rate_max: float = Field(45.0, gt=0, le=360, description="deg/s")
    altitude: tuple[Annotated[float, Field(ge=-100, le=1000)],
                    Annotated[float, Field(ge=-100, le=1000)]] = Field(
        (1.0, 1.4), description="flight band for viewpoints and paths (world z, m)"
    )
    setpoint_rate: float = Field(20.0, ge=20, le=200, description="Hz")
    safety_margin: float = Field(
        0.5, ge=0, le=10, description="added to the drone radius, m (>= the braking distance "
        "v_max^2 / 2 a_max, so a swing wide on a turn cannot reach a trunk)")
    min_separation: float = Field(1.5, gt=0, le=100, description="between drones, m")
    geofence_margin: float = Field(1.0, ge=0, le=100, description="beyond the exploration "
                                   "bounds, m")
    fly_unknown: bool = Field(
        False, description="plan through unknown space, as FAME/FUEL's optimistic map; the "
        "drone still flies only into space its sensor has seen (it stops short of unseen "
        "space ahead and looks at it: fp_flight/control/look_ahead.py). Default: true with "
        "sensor.model = 'depth', false with the LiDAR")
    yaw_mode: Literal["target", "path"] = Field(
        "target", description="'target': turn to the viewpoint's yaw at once; 'path': look "
        "along the path (2 s ahead), the viewpoint's yaw over the last 1.5 s (FUEL/FAME's "
        "planYawExplore). Default: 'path' with sensor.model = 'depth', else 'target'")

    @model_validator(mode="after")
    def _check(self) -> LimitsConfig:
        if self.altitude[0] >= self.altitude[1]:
            raise ValueError("limits.altitude must be (low, high) with low < high")
        return self


class MapConfig(_Section):
    """Onboard occupancy map."""

    voxel: float = Field(0.2, ge=0.02, le=5, description="m")
    icp_voxel: float = Field(0.5, ge=0.02, le=5, description="KISS-ICP voxel, m")
    icp_points_per_voxel: int = Field(
        10, ge=1, le=100, description="KISS-ICP local map points kept per voxel")
    icp_convergence: float = Field(
        1e-3, gt=0, le=0.1, description="KISS-ICP convergence criterion (norm of the last "
        "step: m and rad); larger is cheaper and, along a hall's walls, drifts")
    icp_dense_source: bool = Field(
        True, description="KISS-ICP registers the scan downsampled at icp_voxel / 2 (thin "
        "trunks keep points) instead of its own 1.5 x icp_voxel source, ~3x cheaper")
    odometry: Literal["lidar", "autopilot"] = Field(
        "lidar", description="where scans are placed from: 'lidar' = KISS-ICP scan matching; "
        "'autopilot' = the autopilot's pose estimate (RTK GNSS, motion capture; in the "
        "emulator ground truth, as in the paper's simulations)")
    attitude_prior: bool = Field(
        True, description="odometry = 'lidar': KISS-ICP predicts each scan's rotation from "
        "the autopilot's attitude (gyro-based, independent of the position source) instead "
        "of a constant-velocity guess")
    axis_range: tuple[Annotated[float, Field(gt=0, le=300)], Annotated[float, Field(gt=0, le=300)],
                      Annotated[float, Field(gt=0, le=300)]] | None = Field(
        None, description="(x, y, z) m: what the exploration map takes of each scan, a box "
        "about the sensor along the world axes (rays are cut where they leave it); the "
        "odometry still uses every return. The paper's hall flights: 10 m in x")


class FroSheConfig(_Section):
    """FroShe-like planner (:mod:`fp_flight.planners.froshe`): Strömbom's sheep rule in metres
    (the swarm processor), the batch size of its K-means, the exploration-rate monitor."""

    r_s: float = Field(10.0, gt=0, le=100, description="m, a sheep reacts to drones this near")
    r_a: float = Field(0.5, ge=0, le=10, description="m, sheep keep this far apart")
    neighbours: int = Field(8, ge=1, le=100, description="sheep in the local centre of mass")
    c: float = Field(1.05, ge=0, le=10, description="cohesion weight (Strömbom 2014)")
    rho_a: float = Field(2.0, ge=0, le=10, description="sheep repulsion weight")
    rho_s: float = Field(1.0, ge=0, le=10, description="drone repulsion weight")
    steps: int = Field(0, ge=0, le=50, description="virtual reaction steps a round; 0 = "
                       "no reaction: every reaction tried slowed the tuning runs "
                       "(benchmarks/results/froshe.md), 4 is the one measured")
    step: float = Field(0.5, ge=0, le=5, description="m a sheep moves a step")
    batch_size: float = Field(4.0, gt=0, le=100, description="m of frontier extent a batch")
    fp_normalized: bool = Field(False, description="divide P(k_c, I | b) by its maximum "
                                "(the paper's Sec. II-D does not)")
    monitor_window: float = Field(6.0, gt=0, le=600, description="s")
    monitor_min_drop: float = Field(0.1, ge=0, le=1, description="fraction of the herd's "
                                    "weight that must go in a window")
    monitor_min_closing: float = Field(1.0, ge=0, le=100, description="m closer in a window")
    monitor_radius: float = Field(2.0, gt=0, le=50, description="m about the herded viewpoint")
    monitor_cooldown: float = Field(20.0, ge=0, le=3600, description="s an area is left")


class PlannerConfig(_Section):
    """Target selection. The paper's weights: (lambda_fp, lambda_m, lambda_d) = (0.6, 0.6, 0.4)."""

    kind: Literal["greedy", "froshe", "fame"] = "greedy"
    fp: bool = True
    clustering: Literal["dpgmm", "kmeans"] = "dpgmm"
    max_components: int | None = Field(None, ge=1, le=100)
    lambda_fp: float = Field(0.6, ge=-100, le=100)
    lambda_m: float = Field(0.6, ge=-100, le=100)
    lambda_d: float = Field(0.4, ge=-100, le=100)
    kappa_fp: float = Field(1.0, ge=-100, le=100)
    kappa_a: float = Field(1.0, ge=-100, le=100)
    kappa_r: float = Field(1.0, ge=-100, le=100)
    replan_period: float = Field(1.0, gt=0, le=60, description="s")
    merge_radius: float = Field(0.5, ge=0, le=10, description="viewpoints closer than this "
                                "merge, m")
    froshe: FroSheConfig = FroSheConfig()


class RadioConfig(_Section):
    """WiFi-style links between drones. ``range`` in metres, or ``"unlimited"``.

    The team key is no mission field (a key in a mission file, committed and shared, is a
    key in clear): ``fp-flight fly`` takes it from ``--team-key-file`` or
    ``FP_FLIGHT_TEAM_KEY``, the emulator draws one per run (:mod:`fp_flight.comms.keys`).
    """

    range: float | Literal["unlimited"] = "unlimited"
    loss: float = Field(0.0, ge=0, le=1)
    latency: float = Field(0.005, ge=0, le=10, description="s")
    bandwidth: float = Field(1_000_000.0, gt=0, le=1e10, description="bytes/s per drone")

    @model_validator(mode="before")
    @classmethod
    def _no_key(cls, data: Any) -> Any:
        if isinstance(data, dict) and "team_key" in data:
            raise ValueError("team_key is not read from missions (a key in a shared file is "
                             "a key in clear): give it to fp-flight fly with --team-key-file "
                             "or FP_FLIGHT_TEAM_KEY")
        return data

    @field_validator("range", mode="before")
    @classmethod
    def _positive(cls, v: Any) -> Any:
        if isinstance(v, float | int) and not isinstance(v, bool) and not (
                0 < v <= MAX_COORD and math.isfinite(v)):
            raise ValueError(f"radio.range must be a finite number of metres in (0, "
                             f"{MAX_COORD:g}] or 'unlimited'")
        return v


class LoggingConfig(_Section):
    """What goes into the MCAP log besides the always-logged topics."""

    scan_every: int = Field(10, ge=0, le=100_000, description="log every n-th scan (0: none)")
    map_period: float = Field(2.0, gt=0, le=3600, description="occupancy snapshot period, s")
    mavlink: bool = True


class SuccessConfig(_Section):
    """The mission succeeds when team coverage reaches ``coverage`` within ``time_limit``."""

    coverage: float = Field(0.95, gt=0, le=1)
    time_limit: float = Field(1200.0, gt=0, le=86_400, description="s (at most a day)")


class WatchdogConfig(_Section):
    """The scan watchdog of every agent: a dead sensor, a cut cable or a forged stream must
    not leave a drone flying blind on a frozen map. No valid scan (one the odometry
    registered) for ``scan_timeout_s`` while flying under the agent's control -> hold
    position (braking within the limits) and warn; scans back -> explore on; still none
    ``land_after_s`` after the hold began -> ``action``: ``land`` (the autopilot's land
    mode), ``rtl`` (its return to launch) or ``hold`` (hold on, explore on if scans
    return). ``scan_timeout_s`` must span at least two scan periods (2 / sensor.rate)."""

    scan_timeout_s: float = Field(1.0, gt=0, le=60, description="s without a valid scan")
    land_after_s: float = Field(10.0, ge=0, le=3600, description="s of holding before "
                                "``action``")
    action: Literal["land", "hold", "rtl"] = "land"


class AutopilotConfig(_Section):
    """What the agent tells its autopilot beyond setpoints.

    ``gps = false``: GPS-denied (indoors, the paper's hall). The agent sends its LiDAR
    odometry as external navigation (MAVLink ODOMETRY, ``fp_flight/vehicle/external_nav``)
    and configures the autopilot's estimator for it before arming (ArduPilot VISO_TYPE,
    EK3_SRC1_*, GPS1_TYPE and a global origin; PX4 EKF2_EV_CTRL, EKF2_HGT_REF,
    EKF2_GPS_CTRL, EKF2_EV_DELAY); the emulated autopilots then navigate on it. Needs
    ``map.odometry = "lidar"``. ``external_nav_delay_ms``: the usual time from a scan's
    stamp to its odometry leaving the agent, written to VISO_DELAY_MS / EKF2_EV_DELAY.
    ``signing_key_file``: a MAVLink 2 signing key (64 hex digits, or a file of them or of
    32 raw bytes) every message to the autopilot is signed with; harness runs give it to
    the emulated autopilots too, which then require it.
    """

    gps: bool = True
    external_nav_delay_ms: float = Field(30.0, ge=0, le=250, description="ms")
    signing_key_file: str | None = None


class Mission(_Section):
    """One run: everything an emulator mission or a flight needs to know."""

    name: str = "mission"
    description: str = ""
    seed: Seed = 0
    world: WorldConfig = WorldConfig()
    team: TeamConfig = TeamConfig()
    sensor: SensorConfig = SensorConfig()
    limits: LimitsConfig = LimitsConfig()
    map: MapConfig = MapConfig()
    planner: PlannerConfig = PlannerConfig()
    radio: RadioConfig = RadioConfig()
    logging: LoggingConfig = LoggingConfig()
    success: SuccessConfig = SuccessConfig()
    watchdog: WatchdogConfig = WatchdogConfig()
    autopilot: AutopilotConfig = AutopilotConfig()
    source: Annotated[str | None, Field(exclude=True)] = None

    @model_validator(mode="before")
    @classmethod
    def _sensor_defaults(cls, data: Any) -> Any:
        """The depth camera (FAME's sensor) sees only ahead: unless the file says
        otherwise, plan through unknown space and look along the path, as FAME/FUEL do."""
        if not isinstance(data, dict):
            return data
        sensor, limits = data.get("sensor"), data.get("limits")
        model = sensor.get("model") if isinstance(sensor, dict) else getattr(sensor, "model",
                                                                              None)
        if model != "depth" or not (limits is None or isinstance(limits, dict)):
            return data
        return {**data, "limits": {"fly_unknown": True, "yaw_mode": "path", **(limits or {})}}

    @model_validator(mode="after")
    def _check(self) -> Mission:
        if self.watchdog.scan_timeout_s < 2.0 / self.sensor.rate:
            raise ValueError(f"watchdog.scan_timeout_s must span at least two scan periods "
                             f"(2 / sensor.rate = {2.0 / self.sensor.rate:g} s)")
        if not self.autopilot.gps and self.map.odometry != "lidar":
            raise ValueError("autopilot.gps = false needs map.odometry = \"lidar\" (the "
                             "autopilot's position then comes from the LiDAR odometry)")
        return self

    def to_toml_dict(self) -> dict[str, Any]:
        """The mission as plain data (for the log's metadata and summaries)."""
        return self.model_dump(mode="json", exclude_none=True)


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``key.sub=value`` overrides (value in TOML syntax, bare words as strings)."""
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise MissionError(f"--set {item!r}: expected key=value, e.g. team.count=3")
        parts = key.strip().split(".")
        node = data
        for p in parts[:-1]:
            child = node.setdefault(p, {})
            if not isinstance(child, dict):
                raise MissionError(f"--set {item!r}: {p!r} is not a section")
            node = child
        node[parts[-1]] = _parse_value(value.strip())
    return data


def _one_line(err: ValidationError, origin: str) -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
    msg = first["msg"]
    if first["type"] == "extra_forbidden":
        msg = "unknown field"
    more = f" (and {err.error_count() - 1} more)" if err.error_count() > 1 else ""
    return f"{origin}: {loc}: {msg}{more}"


def mission_from_dict(
    data: dict[str, Any], origin: str = "mission", overrides: list[str] | None = None
) -> Mission:
    """Validate plain data as a mission; ``origin`` names it in error messages."""
    data = apply_overrides(copy.deepcopy(data), overrides or [])
    try:
        return Mission.model_validate(data).model_copy(update={"source": origin})
    except ValidationError as err:
        raise MissionError(_one_line(err, origin)) from None


def load_mission(path: str | Path, overrides: list[str] | None = None) -> Mission:
    """Read and validate a mission file. Raises :class:`MissionError` (one line)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MissionError(f"{path}: no such mission file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise MissionError(f"{path}: cannot read: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise MissionError(f"{path}: not valid TOML: {err}") from None
    if not data:  # an empty file would silently fly the full default 50 m mission
        raise MissionError(f"{path}: empty mission file (set at least its name; every "
                           "other field has a default)")
    data.setdefault("name", path.stem)
    return mission_from_dict(data, str(path), overrides)
