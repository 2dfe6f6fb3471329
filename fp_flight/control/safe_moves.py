"""Two guards between the plan and the setpoint limiter, world frame ENU (m, m/s).

- :func:`braking_run_first`: a new path that turns away from the drone's velocity starts
  with the run the drone makes when it brakes at ``a_max`` straight on. A trajectory keeps
  only the velocity along its first segment; the momentum across it carried drones up to
  ``v^2 / 2 a_max`` off a path whose margin only covers the swing wide on its own turns.
- :func:`safe_separation`: a separation push (m/s, from
  :func:`fp_flight.planners.separation_velocity`) applied only where it keeps the setpoint
  clear of obstacles: peers pushed drones into trunks.

Both check the map at a tight clearance (the drone's radius plus one voxel: what may not
be entered at all), not the planner's inflated one, which a drone swerving near a trunk
is already inside.
"""

from __future__ import annotations

import math

import numpy as np

from fp_flight.control.paths import DenseCrop, DenseMap, path_blocked
from fp_flight.control.setpoint import Setpoint

BRAKE_TURN_DEG = 30.0
"""A path turning more than this (deg) from the velocity starts with a braking run."""
BRAKE_MIN_SPEED = 0.2
"""Below this speed (m/s) a path starts without a braking run."""
SEPARATION_LEAD_S = 0.5
"""A separation push (m/s) also moves the position setpoint this far ahead (s), so the
autopilot's position loop does not pull the drone back towards the peer."""


def braking_run_first(path: np.ndarray, velocity: np.ndarray | None, a_max: float,
                      source: DenseMap | DenseCrop, clearance: float,
                      allow_unknown: bool = False) -> np.ndarray | None:
    """``path`` ((K, 3), from the drone's position) with the braking run's end inserted
    after its first point when the path turns more than ``BRAKE_TURN_DEG`` from
    ``velocity`` (and back to the start when the way on from there is blocked); the path
    unchanged when it does not turn; None when the braking run itself is blocked in
    ``source`` at ``clearance`` (the caller should rather fly on what it flies)."""
    speed = 0.0 if velocity is None else float(np.linalg.norm(velocity))
    if speed < BRAKE_MIN_SPEED or len(path) < 2:
        return path
    first = path[1] - path[0]
    if first @ velocity >= speed * np.linalg.norm(first) * math.cos(math.radians(BRAKE_TURN_DEG)):
        return path
    stop = path[0] + velocity * speed / (2 * a_max)
    if path_blocked(source, np.vstack([path[0], stop]), clearance, allow_unknown, 0.0):
        return None
    back = path_blocked(source, np.vstack([stop, path[1]]), clearance, allow_unknown, 0.0)
    return np.vstack([path[0], stop, *([path[0]] if back else []), path[1:]])


def safe_separation(sp: Setpoint, push: np.ndarray, position: np.ndarray,
                    crop: DenseCrop | None, clearance: float, a_max: float,
                    allow_unknown: bool = False) -> Setpoint | None:
    """``sp`` pushed by ``push`` (m/s) if the drone's runs are clear in ``crop`` at
    ``clearance``: from ``position`` through the pushed setpoint to where it stops (braking
    at ``a_max`` from the pushed velocity), and from ``position`` along the pushed velocity
    for ``SEPARATION_LEAD_S`` then braking; else pushed by the part of ``push`` along ``sp``'s
    velocity (yield, or go ahead, on a path already cleared) if that is clear; else None.
    Without a crop (no plan yet) the whole push."""
    v = np.asarray(sp.velocity, dtype=float)
    speed = float(np.linalg.norm(v))
    along = (push @ v) / speed**2 * v if speed > 0.05 else np.zeros(3)
    for dv in (push, along):
        if not np.any(dv):
            continue
        pos = np.asarray(sp.position, dtype=float) + dv * SEPARATION_LEAD_S
        w = v + dv
        stop = w * float(np.linalg.norm(w)) / (2 * a_max)
        p0 = np.asarray(position, dtype=float)
        # the setpoint's run, and the drone's own along the commanded velocity (the two part
        # when the push cancels the path's velocity and the trajectory runs on)
        runs = (np.vstack([p0, pos, pos + stop]),
                np.vstack([p0, p0 + w * SEPARATION_LEAD_S + stop]))
        if crop is None or not any(
                path_blocked(window(crop, run, clearance), run, clearance, allow_unknown, 0.0)
                for run in runs):
            return Setpoint(sp.t_ns, pos, v + dv, sp.yaw_deg)
    return None


def window(crop: DenseCrop, points: np.ndarray, pad: float) -> DenseCrop:
    """The part of ``crop`` around ``points`` ((M, 3) m) grown by ``pad`` plus two voxels,
    so checks near the drone do not inflate the whole map (whole voxels, same origin
    convention: min corner)."""
    v = crop.voxel
    lo = np.floor((points.min(axis=0) - pad - 2 * v - crop.origin) / v).astype(int)
    hi = np.ceil((points.max(axis=0) + pad + 2 * v - crop.origin) / v).astype(int)
    lo = np.clip(lo, 0, crop.states.shape)
    hi = np.clip(hi, lo, crop.states.shape)
    states = crop.states[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    return DenseCrop(crop.origin + lo * v, states, v)
