"""A Livox Mid-360-like LiDAR emulated by ray casting with Open3D.

Pattern: ``fov_h`` horizontal (default 360 deg), ``fov_v`` vertical (default -7..+52
deg), ``points`` rays per sweep at ``rate`` Hz. Ray ``j`` of sweep ``n`` fires at
``t_j = j / (points * rate)`` seconds after the sweep start, at azimuth
``fov_h * (frac(j / points + n phi) - 1/2)`` (phi the golden ratio, so every sweep is
rotated; 0 = the sensor's x axis) and an elevation whose sine is uniform over the FoV
(equal density per solid angle) drawn from the golden-ratio Kronecker sequence of the
global ray index ``n * points + j``. The pattern never repeats and fills the FoV in
over time, like the Mid-360's rosette.

Frames: the sensor frame is x forward, y left, z up. ``scan`` takes world-from-SENSOR
poses at the sweep start and end; each ray is cast from the pose interpolated at its
own time and its return is expressed in the sensor frame at that time, so a moving
sensor's scan is skewed exactly like a real one (deskew with the per-point times). The
mount (``mount_pitch_deg`` nose down, then ``mount_roll_deg``) gives
``body_from_sensor``; ``sensor_pose(world_from_body)`` composes it.

Returns: no return beyond ``range`` (max range) or below ``min_range``; a per-axis
limit ``axis_range`` = (x, y, z) drops returns with ``|p_axis| > limit`` in the sensor
frame (the paper's flights limited x to 10 m); Gaussian range noise ``noise`` (m, std)
along the ray; each return dropped with probability ``dropout``. Never NaN. With
``no_return`` a ray that meets nothing within range is reported as a point at
``NO_RETURN_FACTOR`` times the range along its direction, as a driver that knows its
firing pattern can: maps carve free space along it up to the range and never mark it
occupied, odometry ignores it (it is beyond range). Without it, sky and far rays would
leave the free space they cross unknown forever.

Height observability: upright at 1.5 m with a 10 m range, the lowest ray (-7 deg) meets
the ground 12.2 m away, beyond range, so the scan holds no ground and vertical drift of
scan matching is unconstrained. A Mid-360 mounted upside down (``mount_roll_deg=180``)
looks -52..+7 deg: at 1.5 m it sees the ground from 1.2 m out to the range (and, like
upright, the volume's 0.5-2.5 m band beyond about 8 m). Equivalently, a driver that
publishes points in the body-aligned frame gives ``fov_v=(-52, 7)`` with no mount;
that is the recommended mission setting (see ``HEIGHT_OBSERVABLE_FOV_V``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d

from emulator.sensors.poses import check_pose, interpolate_rays, pose_matrix

GOLDEN = 0.6180339887498949
NO_RETURN_FACTOR = 2.0
"""No-return rays (``no_return``) are reported at this multiple of the range."""
HEIGHT_OBSERVABLE_FOV_V = (-52.0, 7.0)
"""Vertical FoV of an inverted Mid-360 in the body-aligned frame: sees the ground."""


@dataclass(frozen=True)
class LidarConfig:
    """Mid-360-like LiDAR. Distances in metres, angles in degrees, rate in Hz.

    ``axis_range``: optional (x, y, z) per-axis limits in the sensor frame (use
    ``float('inf')`` for an unlimited axis). ``seed`` seeds noise and dropouts.
    """

    points: int = 20_000
    rate: float = 10.0
    range: float = 10.0
    min_range: float = 0.3
    fov_v: tuple[float, float] = (-7.0, 52.0)
    fov_h: float = 360.0
    mount_pitch_deg: float = 0.0
    mount_roll_deg: float = 0.0
    axis_range: tuple[float, float, float] | None = None
    noise: float = 0.02
    dropout: float = 0.0
    seed: int = 0
    threads: int = 1
    no_return: bool = False

    def __post_init__(self) -> None:
        lo, hi = self.fov_v
        if not (self.points >= 1 and self.rate > 0 and self.range > 0):
            raise ValueError("LidarConfig: points >= 1, rate > 0 and range > 0 required")
        if not (0 <= self.min_range < self.range):
            raise ValueError("LidarConfig: 0 <= min_range < range required")
        if not (-90.0 <= lo < hi <= 90.0):
            raise ValueError(f"LidarConfig: fov_v needs -90 <= lo < hi <= 90, got {self.fov_v}")
        if not (0.0 <= self.dropout < 1.0 and self.noise >= 0.0):
            raise ValueError("LidarConfig: 0 <= dropout < 1 and noise >= 0 required")
        if not 0.0 < self.fov_h <= 360.0:
            raise ValueError(f"LidarConfig: fov_h must lie in (0, 360] deg, got {self.fov_h}")
        if self.axis_range is not None and (
            len(self.axis_range) != 3 or any(not a > 0 for a in self.axis_range)
        ):
            raise ValueError("LidarConfig: axis_range must be three positive limits")


@dataclass
class Lidar:
    """Casts one sweep per :meth:`scan` call into an Open3D ``RaycastingScene``."""

    config: LidarConfig
    scene: o3d.t.geometry.RaycastingScene
    sweeps: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng([self.config.seed, 4])

    @property
    def period(self) -> float:
        """Duration of one sweep, s."""
        return 1.0 / self.config.rate

    @property
    def body_from_sensor(self) -> np.ndarray:
        """The mount: 4x4 transform from the sensor frame to the body frame."""
        c = self.config
        return pose_matrix(pitch=np.radians(c.mount_pitch_deg), roll=np.radians(c.mount_roll_deg))

    def sensor_pose(self, world_from_body: np.ndarray) -> np.ndarray:
        """world-from-sensor for a body pose (4x4)."""
        return check_pose(world_from_body, "world_from_body") @ self.body_from_sensor

    def pattern(self, sweep: int) -> tuple[np.ndarray, np.ndarray]:
        """Unit ray directions (N, 3) in the sensor frame and fire times (N,) s of one
        sweep (see the module doc)."""
        c = self.config
        j = np.arange(c.points, dtype=np.float64)
        az = np.radians(c.fov_h) * (np.mod(j / c.points + sweep * GOLDEN, 1.0) - 0.5)
        u = np.mod((sweep * c.points + j) * GOLDEN + 0.5 * GOLDEN, 1.0)
        s_lo, s_hi = np.sin(np.radians(c.fov_v))
        sin_el = s_lo + u * (s_hi - s_lo)
        cos_el = np.sqrt(1.0 - sin_el * sin_el)
        d = np.column_stack([cos_el * np.cos(az), cos_el * np.sin(az), sin_el])
        return d, j / (c.points * c.rate)

    def scan(
        self, pose_start: np.ndarray, pose_end: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """One sweep between two world-from-sensor poses (4x4; ``pose_end`` defaults to
        a still sensor). Returns points (M, 3) float32 in the sensor frame at each point's
        time and times (M,) float32 in seconds since the sweep start, ascending, in
        [0, 1/rate)."""
        c = self.config
        p0 = check_pose(pose_start, "pose_start")
        p1 = p0 if pose_end is None else check_pose(pose_end, "pose_end")
        d, times = self.pattern(self.sweeps)
        self.sweeps += 1
        origins, dirs = interpolate_rays(p0, p1, times * c.rate, d)
        rays = np.empty((len(d), 6), np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = dirs
        hit = self.scene.cast_rays(o3d.core.Tensor(rays), nthreads=c.threads)
        r = hit["t_hit"].numpy().astype(np.float64)
        fired = np.ones(len(r), bool)
        if c.dropout > 0.0:
            fired = self._rng.random(len(r)) >= c.dropout
        missed = fired & ~(np.isfinite(r) & (r <= c.range))
        keep = fired & ~missed
        miss_d, miss_t = d[missed], times[missed]
        d, r, times = d[keep], r[keep], times[keep]
        if c.noise > 0.0:
            r = r + self._rng.normal(0.0, c.noise, len(r))
        pts = d * r[:, None]
        keep = (r >= c.min_range) & (r <= c.range)
        if c.axis_range is not None:
            keep &= np.all(np.abs(pts) <= np.asarray(c.axis_range), axis=1)
        pts, times = pts[keep], times[keep]
        if c.no_return and len(miss_d):
            pts = np.vstack([pts, miss_d * (c.range * NO_RETURN_FACTOR)])
            times = np.concatenate([times, miss_t])
            order = np.argsort(times, kind="stable")
            pts, times = pts[order], times[order]
        return pts.astype(np.float32), times.astype(np.float32)
