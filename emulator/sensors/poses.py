"""Rigid transforms for the sensors: 4x4 homogeneous matrices, world ENU metres.

A pose ``T`` maps points of a child frame into its parent (``p_parent = T @ p_child``).
Body frame: x forward, y left, z up (FLU). Interpolation between two poses is linear
in translation and geodesic (slerp) in rotation, vectorised over many times.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def pose_matrix(
    x: float = 0.0,
    y: float = 0.0,
    z: float = 0.0,
    yaw: float = 0.0,
    pitch: float = 0.0,
    roll: float = 0.0,
) -> np.ndarray:
    """4x4 pose from a position (m) and yaw, pitch, roll (rad; intrinsic z-y'-x'';
    positive pitch = nose down about +y)."""
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    t[:3, 3] = (x, y, z)
    return t


def check_pose(pose: np.ndarray, name: str = "pose") -> np.ndarray:
    """Validate a finite 4x4 rigid transform; raises ValueError with a one-line message."""
    p = np.asarray(pose, dtype=np.float64)
    if p.shape != (4, 4) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be a finite 4x4 matrix, got shape {p.shape}")
    r = p[:3, :3]
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) <= 0:
        raise ValueError(f"{name} rotation is not a proper rotation matrix")
    return p


def interpolate_rays(
    pose_start: np.ndarray, pose_end: np.ndarray, s: np.ndarray, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rays of a moving sensor: for each fraction ``s`` (N,) in [0, 1] of the way from
    ``pose_start`` to ``pose_end``, the interpolated origin (N, 3) and the child-frame
    ``directions`` (N, 3) rotated into the parent frame (N, 3). Rodrigues' formula on
    the relative rotation, vectorised (scipy's per-time rotation objects are ~10x slower).
    """
    s = np.asarray(s, dtype=np.float64)
    t0, t1 = pose_start[:3, 3], pose_end[:3, 3]
    origins = t0[None] + s[:, None] * (t1 - t0)[None]
    r0 = pose_start[:3, :3]
    omega = Rotation.from_matrix(r0.T @ pose_end[:3, :3]).as_rotvec()
    angle = float(np.linalg.norm(omega))
    v = np.asarray(directions, dtype=np.float64)
    if angle > 1e-12:
        k = omega / angle
        phi = s * angle
        c, sn = np.cos(phi)[:, None], np.sin(phi)[:, None]
        v = v * c + np.cross(k[None], v) * sn + np.outer(v @ k, k) * (1.0 - c)
    return origins, v @ r0.T
