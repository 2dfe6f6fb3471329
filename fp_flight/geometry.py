"""Rigid-body geometry of the onboard side: poses, the sensor mount, sensor <-> body.

Frames: world ENU (metres, z up); body x forward, y left, z up; the sensor frame likewise
(x forward). A pose ``T_a_b`` is an (4, 4) homogeneous a-from-b transform.

Angles: every function here takes and returns **radians** (yaw ENU, from +x towards +y;
pitch positive nose down). Values that carry degrees keep a ``_deg`` suffix (or are mission
file fields, documented in degrees) and are converted with :func:`math.radians` at the call,
e.g. ``pose_matrix(p, math.radians(state.yaw_deg))``.

The emulator has its own ``emulator.sensors.poses.pose_matrix`` (fp_flight must not import
the emulator, nor the emulator's sensors fp_flight).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "body_pose_from_sensor",
    "checked_pose",
    "mount_transform",
    "planar_pose",
    "pose_matrix",
    "sensor_pose_from_body",
    "yaw_of",
]


def pose_matrix(position: np.ndarray, yaw: float = 0.0, pitch: float = 0.0) -> np.ndarray:
    """World-from-body (4, 4) from a position (m), an ENU yaw (rad, from +x, CCW) and a
    nose-down pitch (rad); the rotation is yaw about z, then pitch about the body's y."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    t = np.eye(4)
    t[:3, :3] = rz @ ry
    t[:3, 3] = position
    return t


def planar_pose(position: np.ndarray, cos_yaw: float, sin_yaw: float) -> np.ndarray:
    """World-from-body (4, 4), level, from a position (m) and the cosine and sine of its
    yaw (for callers that already have them, e.g. over a whole sweep at once)."""
    t = np.eye(4)
    t[:2, :2] = [[cos_yaw, -sin_yaw], [sin_yaw, cos_yaw]]
    t[:3, 3] = position
    return t


def mount_transform(mount_pitch: float) -> np.ndarray:
    """Body-from-sensor (4, 4) of the LiDAR: at the body origin, pitched nose down by
    ``mount_pitch`` (rad)."""
    return pose_matrix(np.zeros(3), 0.0, mount_pitch)


def yaw_of(T: np.ndarray) -> float:
    """ENU yaw (rad, from +x, CCW, in [-pi, pi]) of a pose or rotation: the heading of its
    x axis projected on the horizontal plane."""
    return math.atan2(T[1, 0], T[0, 0])


def sensor_pose_from_body(T_world_body: np.ndarray, T_body_sensor: np.ndarray) -> np.ndarray:
    """World-from-sensor (4, 4) from world-from-body and the body-from-sensor extrinsic."""
    return checked_pose(T_world_body) @ checked_pose(T_body_sensor)


def body_pose_from_sensor(T_world_sensor: np.ndarray, T_body_sensor: np.ndarray) -> np.ndarray:
    """World-from-body (4, 4) from world-from-sensor and the body-from-sensor extrinsic."""
    return checked_pose(T_world_sensor) @ np.linalg.inv(checked_pose(T_body_sensor))


def checked_pose(T: np.ndarray) -> np.ndarray:
    """A float64 copy of ``T``; raises ValueError unless it is a finite (4, 4) matrix."""
    T = np.asarray(T, np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError("a pose must be a finite (4, 4) matrix")
    return T.copy()
