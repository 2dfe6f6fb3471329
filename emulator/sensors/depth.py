"""A depth camera (FAME-like setups) emulated by ray casting with Open3D.

Pinhole, ``fov_h`` x ``fov_v`` (default 80 x 60 deg), ``width`` x ``height`` pixels,
global shutter. Camera frame: x forward (the optical axis), y left, z up, like the body.
Pixel (u, v) (u to the right, v down, centres at +0.5) looks along
``(1, -(u + 0.5 - w/2) / fx, -(v + 0.5 - h/2) / fy)`` with ``fx = (w/2) / tan(fov_h/2)``.
Returns have depth (x) within ``[min_range, range]``; Gaussian noise ``noise`` (m) on
the depth, scaled by ``(depth / 1 m)^2`` if ``quadratic_noise`` (stereo-like); each
pixel dropped with probability ``dropout``. With ``no_return`` a pixel that sees nothing
within range is reported at depth ``range`` (times ``1 + NO_RETURN_EPS``) along its ray,
as a depth image's saturated pixel: its distance from the camera is beyond ``range`` for
every pixel, so a map that takes points beyond its max range as no-return rays (as
``VoxelMap.integrate`` does) carves free space along it. A depth image gives every pixel,
and FUEL/FAME's mapper (``MapROS::proessDepthImage`` then ``SDFMap::inputPointCloud``)
marks a pixel without a return free up to ``sdf_map/max_ray_length``. Never NaN.
``scan`` has the LiDAR's signature; all pixels are exposed at the start pose, so every
time is 0.

Frames, as the LiDAR's: the sensor frame sits on the body pitched ``mount_pitch_deg``
nose down (``body_from_sensor``, ``sensor_pose(world_from_body)``); the camera's optical
axis is raised ``elevation_deg`` above the sensor frame's x axis (so the image spans
elevations ``elevation_deg +- fov_v / 2`` in that frame), and points are returned in the
sensor frame (with ``elevation_deg = 0``, the camera frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d

from emulator.sensors.poses import check_pose, pose_matrix

NO_RETURN_EPS = 1e-6
"""No-return pixels (``no_return``) lie this fraction beyond the range in depth, so even a
pixel on the optical axis is farther than the range."""


@dataclass(frozen=True)
class DepthConfig:
    """Depth camera. Angles in degrees, distances in metres, rate in Hz."""

    width: int = 160
    height: int = 120
    fov_h: float = 80.0
    fov_v: float = 60.0
    rate: float = 10.0
    range: float = 10.0
    min_range: float = 0.3
    noise: float = 0.02
    quadratic_noise: bool = False
    dropout: float = 0.0
    seed: int = 0
    threads: int = 1
    mount_pitch_deg: float = 0.0
    elevation_deg: float = 0.0
    no_return: bool = False

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError("DepthConfig: width and height must be >= 1")
        if not (0 < self.fov_h < 180 and 0 < self.fov_v < 180):
            raise ValueError("DepthConfig: fov_h and fov_v must lie in (0, 180) deg")
        if not (0 <= self.min_range < self.range and self.rate > 0):
            raise ValueError("DepthConfig: 0 <= min_range < range and rate > 0 required")
        if not (0.0 <= self.dropout < 1.0 and self.noise >= 0.0):
            raise ValueError("DepthConfig: 0 <= dropout < 1 and noise >= 0 required")


@dataclass
class DepthCamera:
    """Renders one depth frame per :meth:`scan` call into a ``RaycastingScene``."""

    config: DepthConfig
    scene: o3d.t.geometry.RaycastingScene
    _rays: np.ndarray = field(init=False, repr=False)
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        c = self.config
        fx = (c.width / 2) / np.tan(np.radians(c.fov_h) / 2)
        fy = (c.height / 2) / np.tan(np.radians(c.fov_v) / 2)
        u, v = np.meshgrid(np.arange(c.width) + 0.5, np.arange(c.height) + 0.5)
        rays = np.column_stack([
            np.ones(u.size), -(u.ravel() - c.width / 2) / fx, -(v.ravel() - c.height / 2) / fy
        ])
        if c.elevation_deg:  # camera -> sensor frame (a rotation: the depth stays the parameter)
            rays = rays @ pose_matrix(pitch=-np.radians(c.elevation_deg))[:3, :3].T
        self._rays = rays.astype(np.float32)  # optical-axis component 1: parameter = depth
        self._rng = np.random.default_rng([c.seed, 5])

    @property
    def body_from_sensor(self) -> np.ndarray:
        """The mount: 4x4 transform from the sensor frame to the body frame."""
        return pose_matrix(pitch=np.radians(self.config.mount_pitch_deg))

    def sensor_pose(self, world_from_body: np.ndarray) -> np.ndarray:
        """world-from-sensor for a body pose (4x4)."""
        return check_pose(world_from_body, "world_from_body") @ self.body_from_sensor

    def scan(
        self, pose_start: np.ndarray, pose_end: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """One frame from the world-from-sensor pose ``pose_start`` (4x4; ``pose_end`` is
        accepted for the LiDAR's signature and ignored). Returns points (M, 3) float32 in
        the sensor frame, row-major pixel order, and times (M,) float32 zeros."""
        c = self.config
        pose = check_pose(pose_start, "pose_start")
        if pose_end is not None:
            check_pose(pose_end, "pose_end")
        rays = np.empty((len(self._rays), 6), np.float32)
        rays[:, :3] = pose[:3, 3]
        rays[:, 3:] = self._rays @ pose[:3, :3].T.astype(np.float32)
        depth = self.scene.cast_rays(o3d.core.Tensor(rays), nthreads=c.threads)["t_hit"]
        depth = depth.numpy()
        keep = np.isfinite(depth) & (depth <= c.range)
        missed = ~keep
        if c.dropout > 0.0:
            kept = self._rng.random(len(depth)) >= c.dropout
            keep &= kept
            missed &= kept
        rays_c, depth = self._rays[keep], depth[keep]
        if c.noise > 0.0:
            scale = (depth / 1.0) ** 2 if c.quadratic_noise else 1.0
            depth = depth + self._rng.normal(0.0, c.noise, len(depth)) * scale
        ok = (depth >= c.min_range) & (depth <= c.range)
        pts = rays_c[ok] * depth[ok, None]
        if c.no_return and missed.any():  # row-major order kept: returns, then misses
            far = self._rays[missed] * np.float32(c.range * (1.0 + NO_RETURN_EPS))
            order = np.argsort(np.concatenate([np.flatnonzero(keep)[ok],
                                               np.flatnonzero(missed)]), kind="stable")
            pts = np.vstack([pts, far])[order]
        return pts.astype(np.float32), np.zeros(len(pts), np.float32)
