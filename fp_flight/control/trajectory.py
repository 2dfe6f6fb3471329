"""A time-parameterised flight along a polyline within speed, acceleration and yaw limits.

World frame ENU (m, m/s, m/s^2, deg); time in ns since mission start. The trajectory is
a chain of constant-acceleration pieces: on each straight segment a trapezoid (accelerate
at ``a_max``, cruise, decelerate), and at each corner a parabolic blend that turns the
velocity at constant speed with ``|a| = a_max``, cutting the corner by at most
``corner_cut`` metres. The velocity is continuous, so between any two sample times
``|v(t2) - v(t1)| <= a_max |t2 - t1|`` whatever the sampling rate; ``|v| <= v_max`` and
``|v_z| <= vz_max`` everywhere; the yaw turns from the start yaw to the goal yaw at no
more than ``yaw_rate_max``: at once (the default), or, with ``look_ahead_s``, along the
path as FUEL/FAME plan it (``FastPlannerManager::planYawExplore``: the heading towards
where the trajectory will be ``look_ahead_s`` later, then the goal yaw over the last
``relax_s``), so that a forward-looking camera sees the way before the drone flies it.
It ends at rest; it starts at rest, or, when replanning in flight, with the part of
``start_velocity`` that points along the first segment (as much of it as the limits
allow), so that a new trajectory continuing in the same direction does not stop and
restart; any remaining mismatch is for the setpoint limiter to smooth. Sampling is
stateless: ``trajectory.sample(t_ns)`` for any time (before the start: the start; after
the end: the goal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fp_flight.clock import NS_PER_S
from fp_flight.control.setpoint import Setpoint, wrap_deg
from fp_flight.mission import LimitsConfig

__all__ = ["LOOK_AHEAD_S", "RELAX_S", "Setpoint", "Trajectory", "TrajectoryLimits"]

LOOK_AHEAD_S = 2.0
"""FUEL/FAME's ``forward_t`` (s): the yaw looks at where the trajectory will be this much later."""
RELAX_S = 1.5
"""FAME's ``manager/relax_time2`` (s): over the trajectory's last this much the yaw turns to
the goal's (no look-ahead waypoints there)."""
YAW_STEP_S = 0.05
"""Time step (s) of the look-ahead yaw table (sampled by linear interpolation)."""
MIN_LOOK_M = 0.1
"""Below this horizontal look-ahead distance (m) the yaw keeps its previous aim."""


@dataclass(frozen=True)
class TrajectoryLimits:
    """Speed (m/s), acceleration (m/s^2), climb/descent speed (m/s), yaw rate (deg/s) and
    the largest distance (m) a corner blend may cut from the path's corner."""

    v_max: float = 1.0
    a_max: float = 1.0
    vz_max: float = 0.5
    yaw_rate_max: float = 45.0
    corner_cut: float = 0.15

    @classmethod
    def from_limits(cls, limits: LimitsConfig, corner_cut: float = 0.15) -> TrajectoryLimits:
        """The mission's flight limits."""
        return cls(limits.v_max, limits.a_max, limits.vz_max, limits.yaw_rate_max, corner_cut)


def _dedupe(path: np.ndarray) -> np.ndarray:
    """The waypoints without repeats (closer than 1 micrometre to the previous one); the
    goal stays exactly the last waypoint."""
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-6
    out = path[keep]
    out[-1] = path[-1]
    return out


class Trajectory:
    """Constant-acceleration pieces; build one with :meth:`along`."""

    def __init__(self, t0_ns: int, times: np.ndarray, p0: np.ndarray, v0: np.ndarray,
                 acc: np.ndarray, goal: np.ndarray, yaw_start: float, yaw_delta: float,
                 limits: TrajectoryLimits, path: np.ndarray,
                 yaw_table: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.t0_ns = int(t0_ns)
        self._times = times  # piece start times, s since t0 (last entry: the end)
        self._p0, self._v0, self._acc = p0, v0, acc
        self.goal = goal
        self._yaw_start, self._yaw_delta = yaw_start, yaw_delta
        self.limits = limits
        self.path = path
        self._yaw_table = yaw_table  # (times s since t0, unwrapped yaw deg), or None

    # -------------------------------------------------------------- building
    @classmethod
    def along(cls, path: np.ndarray, start_time_ns: int,
              limits: LimitsConfig | TrajectoryLimits, start_yaw_deg: float = 0.0,
              end_yaw_deg: float | None = None,
              start_velocity: np.ndarray | None = None,
              look_ahead_s: float | None = None, relax_s: float = RELAX_S) -> Trajectory:
        """The fastest trajectory of this kind along ``path`` ((K,3) waypoints, world ENU,
        K >= 1), from ``start_time_ns`` to rest at the last waypoint. ``start_velocity``
        (m/s, world ENU; None = at rest) sets the initial speed along the first segment.
        The yaw turns towards ``end_yaw_deg`` (None: keep the start yaw) at once, or with
        ``look_ahead_s`` (s) along the path first (:meth:`_look_ahead_yaw`)."""
        lim = limits if isinstance(limits, TrajectoryLimits) else TrajectoryLimits.from_limits(
            limits)
        pts = np.asarray(path, dtype=float).reshape(-1, 3)
        if len(pts) == 0 or not np.all(np.isfinite(pts)):
            raise ValueError("a trajectory needs at least one finite waypoint")
        pts = _dedupe(pts)
        a = lim.a_max
        seg = np.diff(pts, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        u = seg / lengths[:, None] if len(seg) else np.zeros((0, 3))
        with np.errstate(divide="ignore"):
            v_seg = np.minimum(lim.v_max, lim.vz_max / np.abs(u[:, 2])) if len(u) else u[:, 0]
        n = len(pts)
        du = np.zeros(n)
        du[1:-1] = np.linalg.norm(u[1:] - u[:-1], axis=1)
        c = np.zeros(n)  # speed through each waypoint
        if start_velocity is not None and n > 1:
            v0 = np.asarray(start_velocity, dtype=float).reshape(3)
            if np.all(np.isfinite(v0)):
                c[0] = min(max(float(v0 @ u[0]), 0.0), v_seg[0])
        for j in range(1, n - 1):
            cap = min(v_seg[j - 1], v_seg[j])
            if du[j] > 1e-12:
                room = min(lim.corner_cut, 0.5 * lengths[j - 1], 0.5 * lengths[j])
                cap = min(cap, math.sqrt(2 * a * room / du[j]))
            c[j] = cap

        def cut(j: int) -> float:  # blend distance on each side of waypoint j
            return c[j] * c[j] * du[j] / (2 * a)

        for i in range(n - 1):  # forward: reachable from the previous corner
            s = max(lengths[i] - cut(i) - cut(i + 1), 0.0)
            c[i + 1] = min(c[i + 1], math.sqrt(c[i] ** 2 + 2 * a * s))
        for i in range(n - 2, -1, -1):  # backward: can brake for the next corner
            s = max(lengths[i] - cut(i) - cut(i + 1), 0.0)
            c[i] = min(c[i], math.sqrt(c[i + 1] ** 2 + 2 * a * s))

        times, p0s, v0s, accs = [], [], [], []
        t = 0.0

        def piece(p: np.ndarray, v: np.ndarray, acc: np.ndarray, dur: float) -> None:
            nonlocal t
            if dur > 1e-12:
                times.append(t)
                p0s.append(p)
                v0s.append(v)
                accs.append(acc)
                t += dur

        for i in range(n - 1):
            ui, ci, cn = u[i], c[i], c[i + 1]
            start = pts[i] + cut(i) * ui
            s = max(lengths[i] - cut(i) - cut(i + 1), 0.0)
            vp = min(v_seg[i], math.sqrt(max((2 * a * s + ci * ci + cn * cn) / 2, 0.0)))
            vp = max(vp, ci, cn)
            d_acc = (vp * vp - ci * ci) / (2 * a)
            d_dec = (vp * vp - cn * cn) / (2 * a)
            d_cru = max(s - d_acc - d_dec, 0.0)
            piece(start, ci * ui, a * ui, (vp - ci) / a)
            piece(start + d_acc * ui, vp * ui, np.zeros(3), d_cru / vp if vp > 0 else 0.0)
            piece(start + (d_acc + d_cru) * ui, vp * ui, -a * ui, (vp - cn) / a)
            j = i + 1
            if j < n - 1 and cn > 0 and du[j] > 1e-12:
                d = cut(j)
                dur = 2 * d / cn
                piece(pts[j] - d * ui, cn * ui, cn * (u[j] - ui) / dur, dur)
        times.append(t)
        yaw0 = wrap_deg(float(start_yaw_deg))
        delta = 0.0 if end_yaw_deg is None else wrap_deg(float(end_yaw_deg) - yaw0)
        empty = np.zeros((0, 3))
        traj = cls(int(start_time_ns), np.asarray(times),
                   np.asarray(p0s) if p0s else empty, np.asarray(v0s) if v0s else empty,
                   np.asarray(accs) if accs else empty, pts[-1].copy(), yaw0, delta, lim, pts)
        if look_ahead_s is not None:
            traj._yaw_table = traj._look_ahead_yaw(float(look_ahead_s), float(relax_s),
                                                   None if end_yaw_deg is None else
                                                   float(end_yaw_deg))
        return traj

    def _look_ahead_yaw(self, look_s: float, relax_s: float,
                        end_yaw_deg: float | None) -> tuple[np.ndarray, np.ndarray]:
        """FUEL's ``planYawExplore`` on our pieces: every ``YAW_STEP_S`` the aim is the
        horizontal heading from the position at t to the one at min(t + look_s, end) (kept
        when that is shorter than ``MIN_LOOK_M``), or ``end_yaw_deg`` over the last
        ``relax_s``; the yaw follows the aim at no more than ``yaw_rate_max`` (FUEL keeps only
        the look-ahead waypoints its yaw rate can reach, then fits a B-spline) and, after the
        motion, turns on to the end yaw. Returns (times s since t0, unwrapped yaw deg)."""
        dur = self.duration_s
        n = max(int(math.ceil(dur / YAW_STEP_S)), 0)
        ts = np.minimum(np.arange(n + 1) * YAW_STEP_S, dur)
        p_now, _ = self.sample_many(self.t0_ns + np.round(ts * NS_PER_S).astype(np.int64))
        t_fut = np.minimum(ts + look_s, dur)
        p_fut, _ = self.sample_many(self.t0_ns + np.round(t_fut * NS_PER_S).astype(np.int64))
        d = p_fut[:, :2] - p_now[:, :2]
        far = np.hypot(d[:, 0], d[:, 1]) >= MIN_LOOK_M
        heading = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
        step = self.limits.yaw_rate_max * YAW_STEP_S
        yaw = self._yaw_start
        aim = yaw
        out_t, out_y = [0.0], [yaw]
        for k in range(1, n + 1):
            if end_yaw_deg is not None and ts[k] >= dur - relax_s:
                aim = end_yaw_deg
            elif far[k]:
                aim = float(heading[k])
            dy = wrap_deg(aim - yaw)
            yaw += math.copysign(min(abs(dy), step * (ts[k] - ts[k - 1]) / YAW_STEP_S), dy)
            out_t.append(float(ts[k]))
            out_y.append(yaw)
        if end_yaw_deg is not None:  # at rest: turn on to the end yaw
            rest = wrap_deg(end_yaw_deg - yaw)
            if abs(rest) > 1e-9:
                out_t.append(out_t[-1] + abs(rest) / self.limits.yaw_rate_max)
                out_y.append(yaw + rest)
        return np.asarray(out_t), np.asarray(out_y)

    # -------------------------------------------------------------- sampling
    @property
    def duration_s(self) -> float:
        """Time from the start to the stop at the goal (the yaw may still be turning)."""
        return float(self._times[-1])

    @property
    def end_ns(self) -> int:
        """Mission time when both the motion and the yaw turn are over."""
        if self._yaw_table is not None:
            end = max(self.duration_s, float(self._yaw_table[0][-1]))
            return self.t0_ns + math.ceil(end * NS_PER_S)
        turn = abs(self._yaw_delta) / self.limits.yaw_rate_max
        return self.t0_ns + math.ceil(max(self.duration_s, turn) * NS_PER_S)

    @property
    def length_m(self) -> float:
        """Length of the waypoint polyline (the flown curve is slightly shorter)."""
        return float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum())

    def done(self, t_ns: int) -> bool:
        """True once the drone should be at rest at the goal with the final yaw."""
        return t_ns >= self.end_ns

    def sample(self, t_ns: int) -> Setpoint:
        """The setpoint at mission time ``t_ns`` (position, velocity, yaw)."""
        t = (int(t_ns) - self.t0_ns) / NS_PER_S
        ts = self._times
        if len(ts) < 2 or t >= ts[-1]:
            p, v = self.goal, np.zeros(3)
        elif t <= 0:
            p, v = self._p0[0], self._v0[0]
        else:
            i = int(np.searchsorted(ts, t, side="right")) - 1
            tau = t - ts[i]
            p = self._p0[i] + self._v0[i] * tau + 0.5 * self._acc[i] * tau * tau
            v = self._v0[i] + self._acc[i] * tau
        if self._yaw_table is not None:
            return Setpoint(int(t_ns), p, v, wrap_deg(float(np.interp(t, *self._yaw_table))))
        turn = min(abs(self._yaw_delta), self.limits.yaw_rate_max * max(t, 0.0))
        yaw = wrap_deg(self._yaw_start + math.copysign(turn, self._yaw_delta))
        return Setpoint(int(t_ns), p, v, yaw)

    def sample_many(self, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (N,3) and velocities (N,3) at many times (vectorised, for checks)."""
        t = (np.asarray(t_ns, dtype=np.int64) - self.t0_ns) / NS_PER_S
        ts = self._times
        if len(ts) < 2:
            return np.tile(self.goal, (len(t), 1)), np.zeros((len(t), 3))
        i = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2)
        tau = np.clip(t - ts[i], 0.0, None)[:, None]
        p = self._p0[i] + self._v0[i] * tau + 0.5 * self._acc[i] * tau * tau
        v = self._v0[i] + self._acc[i] * tau
        before, after = t <= 0, t >= ts[-1]
        p[before], v[before] = self._p0[0], self._v0[0]
        p[after], v[after] = self.goal, 0.0
        return p, v
