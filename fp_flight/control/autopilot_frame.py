"""Setpoints from the map frame into the autopilot's local frame.

The agent plans in its map frame (the LiDAR odometry's world ENU, metres); the autopilot
flies its setpoints in its own local frame (ENU here; the vehicle link does the NED part).
The two agree only when the odometry feeds the autopilot's estimator (external vision). When
they do not (GNSS, an optical-flow estimate, the emulator's ground truth) the odometry's drift
``e`` is the gap between them, and a map-frame setpoint flown in the autopilot's frame puts
the drone ``e`` away from where the map says it is: next to a trunk, the drift comes straight
off the safety margin.

:class:`AutopilotFrame` measures that gap as a translation, at the odometry's own stamps
(``observe``: the map pose of a registered scan, at mid-sweep) against the autopilot's
positions recorded every control tick (``record``, into a
:class:`~fp_flight.pose_history.PoseHistory` that answers only the stamps it brackets) and
interpolated to the same stamp, so the scan latency (50-150 ms, 5-15 cm at 1 m/s) is not
mistaken for drift and does not jitter the setpoints. The applied offset slews towards the
measured one at no more than ``max_rate`` (m/s), so a correction never makes a setpoint jump;
the limiter downstream still bounds every step. A translation is enough: what matters near an
obstacle is the error where the drone is.

Only the horizontal part is applied by default (``vertical=False``): the autopilot's height
(barometer, rangefinder; truth in the emulator) is the better reference for the flight band,
and KISS-ICP drifts fastest in z under a pitched LiDAR among vertical trunks (0.3 m in 40 s
measured in the 20 m CI forest), which would otherwise carry the drone out of the band. Trunks
are vertical: their clearance is horizontal.

Thread-safe: the control loop records and converts, the perception thread observes.
"""

from __future__ import annotations

import threading

import numpy as np

from fp_flight.clock import NS_PER_S
from fp_flight.control.setpoint import Setpoint
from fp_flight.pose_history import PoseHistory

__all__ = ["AutopilotFrame"]


class AutopilotFrame:
    """Autopilot-minus-map translation (world ENU, m), measured at odometry stamps.

    ``horizon_s``: how much autopilot history is kept (s; longer than the scan latency);
    ``max_rate``: fastest change of the applied offset (m/s); ``max_offset``: a measured
    gap larger than this (m) is taken for a glitch and ignored (counted in ``rejected``);
    ``vertical``: also apply the z offset (see the module doc).
    """

    def __init__(self, horizon_s: float = 1.0, max_rate: float = 0.1,
                 max_offset: float = 5.0, vertical: bool = False) -> None:
        self._history = PoseHistory(horizon_s, hold_ns=0)
        self.max_rate = float(max_rate)
        self.max_offset = float(max_offset)
        self._axes = np.array([1.0, 1.0, 1.0 if vertical else 0.0])
        self.rejected = 0
        self._target = np.zeros(3)
        self._applied = np.zeros(3)
        self._applied_t: int | None = None
        self._lock = threading.Lock()

    @property
    def target(self) -> np.ndarray:
        """The latest measured autopilot-minus-map offset (m), on the applied axes."""
        with self._lock:
            return self._target.copy()

    def record(self, t_ns: int, autopilot_position: np.ndarray) -> None:
        """The autopilot's reported position (its local frame, ENU m) at mission time
        ``t_ns``; non-finite or out-of-order samples are ignored."""
        self._history.add(t_ns, autopilot_position)

    def observe(self, stamp_ns: int, map_position: np.ndarray) -> bool:
        """The map-frame position (m) the odometry gives for ``stamp_ns``; updates the
        measured offset and returns True when the autopilot history brackets the stamp."""
        m = np.asarray(map_position, dtype=float).reshape(3)
        if not np.all(np.isfinite(m)):
            self.rejected += 1
            return False
        ap = self._history.position_at(int(stamp_ns))
        if ap is None:
            return False
        gap = (ap - m) * self._axes
        if float(np.linalg.norm(gap)) > self.max_offset:
            self.rejected += 1
            return False
        with self._lock:
            self._target = gap
        return True

    def offset(self, t_ns: int) -> np.ndarray:
        """The applied autopilot-minus-map offset (m) at mission time ``t_ns``: the
        measured one, approached at no more than ``max_rate``."""
        with self._lock:
            if self._applied_t is None or t_ns <= self._applied_t:
                self._applied_t = int(t_ns) if self._applied_t is None else self._applied_t
                return self._applied.copy()
            step = self.max_rate * (t_ns - self._applied_t) / NS_PER_S
            d = self._target - self._applied
            n = float(np.linalg.norm(d))
            self._applied = self._target.copy() if n <= step else self._applied + d * (step / n)
            self._applied_t = int(t_ns)
            return self._applied.copy()

    def to_autopilot(self, sp: Setpoint) -> Setpoint:
        """A map-frame setpoint in the autopilot's frame (position shifted by the offset;
        velocity and yaw unchanged: the offset is a translation)."""
        return Setpoint(t_ns=sp.t_ns, position=sp.position + self.offset(sp.t_ns),
                        velocity=sp.velocity, yaw_deg=sp.yaw_deg)
