"""Scan placement from the autopilot's own pose estimate instead of scan matching.

Where the vehicle's estimator is already accurate (RTK GNSS outdoors, a motion-capture or
external-vision feed indoors; in the emulator, ground truth, as in the paper's simulations,
whose localisation error is minimal), the map can be built from the autopilot's pose and
KISS-ICP is not needed. :class:`AutopilotOdometry` has the interface of
:class:`~fp_flight.perception.odometry.LidarOdometry` (``register(scan) -> OdometryResult``)
so the agent uses either.

Frames and time: :class:`PoseHistory` holds world-from-body poses (ENU metres, ENU yaw in
degrees) stamped in the agent's clock (ns since mission start); scans are in the sensor
frame with per-point times in seconds since ``scan.stamp_ns``. Every point is placed with the
body pose interpolated at its own time (deskewing the sweep); no-return rays (beyond range,
no time of their own) with the mid-sweep pose. The body's roll and pitch are taken as zero:
the telemetry carries only yaw (a multirotor at 1 m/s^2 tilts by up to 6 degrees, a few
decimetres at 10 m range; use ``map.odometry = "lidar"`` where that matters).
"""

from __future__ import annotations

import threading
import time
from collections import deque

import numpy as np

from fp_flight.perception.filters import filter_scan
from fp_flight.perception.odometry import OdometryConfig, OdometryResult
from fp_flight.perception.scan import Scan

MAX_EXTRAPOLATION_NS = 200_000_000
"""A point may be placed this far (ns) past the newest pose by holding its velocity; a
scan reaching further ahead of the telemetry is rejected (``autopilot pose too old``)."""


class PoseHistory:
    """The last ``horizon_s`` seconds of autopilot poses, thread-safe (the control loop
    adds, the perception thread reads)."""

    def __init__(self, horizon_s: float = 2.0) -> None:
        self.horizon_ns = int(horizon_s * 1e9)
        self._samples: deque[tuple[int, float, float, float, float]] = deque()
        self._lock = threading.Lock()

    def add(self, stamp_ns: int, position: np.ndarray, yaw_deg: float) -> None:
        """Record the pose (world ENU m, yaw deg) the autopilot reported at ``stamp_ns``;
        non-finite or out-of-order samples are ignored."""
        x, y, z = (float(v) for v in position)
        if not all(np.isfinite((x, y, z, yaw_deg))):
            return
        with self._lock:
            if self._samples and stamp_ns <= self._samples[-1][0]:
                return
            self._samples.append((int(stamp_ns), x, y, z, float(yaw_deg)))
            while self._samples[0][0] < stamp_ns - self.horizon_ns:
                self._samples.popleft()

    def __len__(self) -> int:
        return len(self._samples)

    def at(self, stamps_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray] | str:
        """Positions (M, 3) and yaws (M,) rad at ``stamps_ns`` (M,), linearly interpolated
        (yaw unwrapped) and held at the newest velocity up to ``MAX_EXTRAPOLATION_NS``
        ahead; or a reason string when a stamp lies outside what the history covers."""
        with self._lock:
            s = np.array(self._samples, dtype=np.float64).reshape(-1, 5)
        if len(s) == 0:
            return "no autopilot pose yet"
        t = np.asarray(stamps_ns, dtype=np.float64)
        if t.min() < s[0, 0]:
            return "scan older than the autopilot pose history"
        if t.max() > s[-1, 0] + MAX_EXTRAPOLATION_NS:
            return "autopilot pose too old"
        yaw = np.unwrap(np.radians(s[:, 4]))
        if len(s) == 1:
            return np.repeat(s[:, 1:4], len(t), axis=0), np.full(len(t), yaw[0])
        ts = np.append(s[:, 0], s[-1, 0] + MAX_EXTRAPOLATION_NS)
        rate = (s[-1] - s[-2]) / max(s[-1, 0] - s[-2, 0], 1.0)  # per ns, for the hold
        ahead = np.vstack([s[:, 1:4], s[-1, 1:4] + rate[1:4] * MAX_EXTRAPOLATION_NS])
        yaws = np.append(yaw, yaw[-1] + (yaw[-1] - yaw[-2]) / max(s[-1, 0] - s[-2, 0], 1.0)
                         * MAX_EXTRAPOLATION_NS)
        pos = np.column_stack([np.interp(t, ts, ahead[:, k]) for k in range(3)])
        return pos, np.interp(t, ts, yaws)


class AutopilotOdometry:
    """Place scans with the autopilot's poses (``history``), the sensor mounted at
    ``T_body_sensor`` (4, 4, body-from-sensor). ``config`` supplies the range limits, the
    sweep period and ``min_points``; the KISS-ICP settings are unused."""

    def __init__(self, config: OdometryConfig, T_body_sensor: np.ndarray,
                 history: PoseHistory) -> None:
        self.config = config
        self.T_body_sensor = np.asarray(T_body_sensor, dtype=np.float64)
        self.history = history
        self.n_rejected = 0
        self.n_registered = 0

    def register(self, scan: Scan) -> OdometryResult:
        """World points of one scan (sensor frame, per-point times in s since
        ``scan.stamp_ns``) and the world-from-sensor pose at mid-sweep."""
        t0 = time.perf_counter()
        cfg = self.config
        stamp = int(scan.stamp_ns + cfg.scan_period_s * 0.5e9)
        clean, counts = filter_scan(scan.points, scan.times, cfg.min_range, cfg.max_range)
        if len(clean) < cfg.min_points:
            return self._reject(stamp, f"too few points ({len(clean)})", counts, t0)
        times = np.clip(clean.times, 0.0, cfg.scan_period_s)
        stamps = np.append(scan.stamp_ns + times * 1e9, stamp)
        placed = self.history.at(stamps)
        if isinstance(placed, str):
            return self._reject(stamp, placed, counts, t0)
        pos, yaw = placed
        c, s = np.cos(yaw), np.sin(yaw)
        r, tr = self.T_body_sensor[:3, :3], self.T_body_sensor[:3, 3]
        body = clean.points @ r.T + tr
        mid = _pose(pos[-1], c[-1], s[-1]) @ self.T_body_sensor
        world = np.column_stack([c[:-1] * body[:, 0] - s[:-1] * body[:, 1] + pos[:-1, 0],
                                 s[:-1] * body[:, 0] + c[:-1] * body[:, 1] + pos[:-1, 1],
                                 body[:, 2] + pos[:-1, 2]])
        if len(clean.beyond):
            world = np.vstack([world, clean.beyond @ mid[:3, :3].T + mid[:3, 3]])
        self.n_registered += 1
        return OdometryResult(mid, True, None, len(clean), _ms(t0), stamp, world, counts)

    def _reject(self, stamp: int, reason: str, counts, t0: float) -> OdometryResult:
        self.n_rejected += 1
        return OdometryResult(np.full((4, 4), np.nan), False, reason, 0, _ms(t0), stamp,
                              np.zeros((0, 3)), counts)


def _pose(position: np.ndarray, c: float, s: float) -> np.ndarray:
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = position
    return t


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3
