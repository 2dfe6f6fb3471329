"""The setpoint: where the drone should be, how fast it should move, where it should face.

World frame (ENU, metres, z up); velocity in m/s; yaw in degrees from +x (east),
counter-clockwise; ``t_ns`` is mission time in nanoseconds. Setpoints are requests: only
:class:`~fp_flight.control.limiter.LimitedSetpoint` (the limiter's output) reaches the
vehicle link.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Setpoint:
    """A requested state at mission time ``t_ns`` (world ENU, m, m/s, deg)."""

    t_ns: int
    position: np.ndarray
    velocity: np.ndarray
    yaw_deg: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec3(self.position))
        object.__setattr__(self, "velocity", _vec3(self.velocity))
        object.__setattr__(self, "yaw_deg", float(self.yaw_deg))
        object.__setattr__(self, "t_ns", int(self.t_ns))


def wrap_deg(angle_deg: float) -> float:
    """Angle in degrees wrapped to [-180, 180)."""
    return (angle_deg + 180.0) % 360.0 - 180.0


def _vec3(v: np.ndarray) -> np.ndarray:
    a = np.array(v, dtype=float).reshape(3)
    a.setflags(write=False)
    return a
