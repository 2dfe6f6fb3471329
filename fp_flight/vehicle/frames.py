"""World ENU <-> autopilot LOCAL_NED, the only place in fp_flight that knows NED.

World frame: ENU metres, origin at the mission origin, z up; yaw in degrees from +x
(east), counter-clockwise. Each autopilot's LOCAL_NED frame has its origin at that
vehicle's home (its start pose in the world frame); NED yaw is in radians from north,
clockwise. The axes swap (x_ned = y_enu, y_ned = x_enu, z_ned = -z_enu) and the home
offset is removed/added here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fp_flight.control.setpoint import wrap_deg


def enu_to_ned_vector(v_enu: np.ndarray) -> np.ndarray:
    """Axis swap for a vector (or (N,3) vectors): ENU -> NED (no offset)."""
    v = np.asarray(v_enu, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ned_to_enu_vector(v_ned: np.ndarray) -> np.ndarray:
    """Axis swap for a vector (or (N,3) vectors): NED -> ENU (no offset). Self-inverse."""
    return enu_to_ned_vector(v_ned)


def enu_yaw_to_ned_rad(yaw_enu_deg: float) -> float:
    """ENU yaw (deg from east, CCW) -> NED yaw (rad from north, CW), wrapped to [-pi, pi)."""
    return math.radians(wrap_deg(90.0 - yaw_enu_deg))


def ned_yaw_rad_to_enu_deg(yaw_ned_rad: float) -> float:
    """NED yaw (rad from north, CW) -> ENU yaw (deg from east, CCW), wrapped to [-180, 180)."""
    return wrap_deg(90.0 - math.degrees(yaw_ned_rad))


@dataclass(frozen=True)
class LocalFrame:
    """One vehicle's LOCAL_NED frame: origin at ``home_enu`` (world ENU, metres)."""

    home_enu: tuple[float, float, float]

    def to_ned(self, p_enu: np.ndarray) -> np.ndarray:
        """World ENU position(s) -> LOCAL_NED position(s) relative to home, metres."""
        return enu_to_ned_vector(np.asarray(p_enu, dtype=float) - np.asarray(self.home_enu))

    def to_enu(self, p_ned: np.ndarray) -> np.ndarray:
        """LOCAL_NED position(s) relative to home -> world ENU position(s), metres."""
        return ned_to_enu_vector(p_ned) + np.asarray(self.home_enu)
