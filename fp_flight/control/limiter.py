"""The final gate of every setpoint: speed, acceleration, yaw rate and the geofence.

:class:`SetpointLimiter` turns any :class:`~fp_flight.control.setpoint.Setpoint` (even
NaN garbage) into a :class:`LimitedSetpoint`, the only type the vehicle link accepts, so
nothing reaches the autopilot without passing here. World frame ENU (m, m/s, deg).

Guarantees for every output ``o`` relative to the previous output ``q`` (dt = time
between them, in seconds):

- speed: ``|o.v| <= v_max`` and ``|o.v_z| <= vz_max``;
- acceleration: ``|o.v - q.v| <= a_max * dt``;
- position steps: ``|o.p - q.p| <= v_max * dt`` and ``|o.p_z - q.p_z| <= vz_max * dt``
  (a jumping position target cannot make the autopilot race);
- yaw: ``|wrap(o.yaw - q.yaw)| <= yaw_rate_max * dt``;
- geofence (mission bounds +- margin): ``o.p`` inside; the velocity component towards
  each face is at most ``sqrt(2 a_max d)`` for distance ``d`` to that face, so it is zero
  on the face and the drone can always brake before it without exceeding ``a_max``.

Inputs with NaN/inf anywhere become a hold (the previous position, velocity braked
towards zero); times that do not advance repeat the previous output. Both are counted.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from fp_flight.clock import NS_PER_S
from fp_flight.control.setpoint import Setpoint, wrap_deg
from fp_flight.mission import LimitsConfig

_ISSUED_BY_LIMITER = object()
_REL_TOL = 1e-9
_VEL_CAP = 1e3  # m/s; inputs beyond this are clipped before any arithmetic

REASONS = ("nan", "time", "speed", "accel", "step", "geofence", "yaw_rate")


@dataclass(frozen=True)
class Geofence:
    """An axis-aligned box in the world frame (ENU, metres)."""

    lo: np.ndarray
    hi: np.ndarray

    def __post_init__(self) -> None:
        lo = np.array(self.lo, dtype=float).reshape(3)
        hi = np.array(self.hi, dtype=float).reshape(3)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
            raise ValueError(f"geofence needs finite lo < hi on every axis, got {lo}, {hi}")
        lo.setflags(write=False)
        hi.setflags(write=False)
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @classmethod
    def from_bounds(cls, lo: np.ndarray, hi: np.ndarray, margin: float) -> Geofence:
        """The mission exploration bounds grown by ``margin`` metres on every side."""
        return cls(np.asarray(lo, float) - margin, np.asarray(hi, float) + margin)

    def contains(self, p: np.ndarray, tol: float = 1e-9) -> bool:
        """True if ``p`` is inside the box (within ``tol`` metres)."""
        p = np.asarray(p, dtype=float)
        return bool(np.all(p >= self.lo - tol) and np.all(p <= self.hi + tol))


@dataclass(frozen=True)
class LimitedSetpoint:
    """A setpoint that passed the limiter (only :class:`SetpointLimiter` makes these).

    ``limited`` tells whether the limiter changed anything; ``reasons`` names which limits
    the input broke (see :data:`REASONS`).
    """

    t_ns: int
    position: np.ndarray
    velocity: np.ndarray
    yaw_deg: float
    limited: bool
    reasons: tuple[str, ...]
    issuer: object = field(repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.issuer is not _ISSUED_BY_LIMITER:
            raise TypeError("LimitedSetpoint is made only by SetpointLimiter.apply()")


def _ro(v: np.ndarray) -> np.ndarray:
    a = np.array(v, dtype=float)
    a.setflags(write=False)
    return a


class SetpointLimiter:
    """Clamp setpoints to ``limits`` and ``geofence``; see the module doc for the rules.

    ``hold_position``/``hold_yaw_deg`` (world ENU, m / deg) give the state to hold if the
    first input is already garbage; :meth:`reset` re-anchors the limiter (e.g. on the
    vehicle's measured pose when control starts).
    """

    def __init__(
        self,
        limits: LimitsConfig,
        geofence: Geofence,
        hold_position: np.ndarray | None = None,
        hold_yaw_deg: float = 0.0,
    ) -> None:
        self.limits = limits
        self.geofence = geofence
        self.counts: Counter[str] = Counter()
        self.n_in = 0
        self.n_limited = 0
        self.last: LimitedSetpoint | None = None
        self._hold = None if hold_position is None else np.asarray(hold_position, float)
        self._hold_yaw = float(hold_yaw_deg)
        self._prev_p = np.zeros(3)
        self._prev_v = np.zeros(3)
        self._prev_yaw = 0.0
        self._prev_t: int | None = None

    def reset(self, position: np.ndarray, yaw_deg: float, t_ns: int,
              velocity: np.ndarray | None = None) -> None:
        """Anchor the limiter at a state (clamped into the geofence and speed limits)."""
        p = np.clip(np.asarray(position, float), self.geofence.lo, self.geofence.hi)
        v = np.zeros(3) if velocity is None else np.asarray(velocity, float)
        v = self._brake_box(p, self._speed_clip(np.clip(v, -_VEL_CAP, _VEL_CAP)))
        self._prev_p, self._prev_v = p, v
        self._prev_yaw = wrap_deg(float(yaw_deg))
        self._prev_t = int(t_ns)

    # ------------------------------------------------------------------ rules
    def _speed_clip(self, v: np.ndarray) -> np.ndarray:
        lim = self.limits
        scale = 1.0
        n = float(np.linalg.norm(v))
        if n > lim.v_max:
            scale = lim.v_max / n
        if abs(v[2]) * scale > lim.vz_max:
            scale = lim.vz_max / abs(v[2])
        return v * scale

    def _brake_bounds(self, p: np.ndarray, slack: np.ndarray | float = 0.0):
        """Velocity box at position ``p`` that still allows braking before each face."""
        a = self.limits.a_max
        up = np.sqrt(2 * a * np.maximum(self.geofence.hi - p, 0.0)) + slack
        down = np.sqrt(2 * a * np.maximum(p - self.geofence.lo, 0.0)) + slack
        return -down, up

    def _brake_box(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        lo, hi = self._brake_bounds(p)
        return np.clip(v, lo, hi)

    def _position_box(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Where the next position may be so that the velocity can still obey the braking
        box after at most ``a_max * dt / sqrt(3)`` of change per axis."""
        a = self.limits.a_max
        m = np.maximum(np.abs(self._prev_v) - a * dt / math.sqrt(3.0), 0.0)
        reach = m * m / (2 * a)
        lo = self.geofence.lo + np.where(self._prev_v < 0, reach, 0.0)
        hi = self.geofence.hi - np.where(self._prev_v > 0, reach, 0.0)
        # the previous position satisfies the box; never let rounding exclude it
        return np.minimum(lo, self._prev_p), np.maximum(hi, self._prev_p)

    # ------------------------------------------------------------------- main
    def apply(self, sp: Setpoint) -> LimitedSetpoint:
        """Limit one setpoint. Never raises for bad values (NaN/inf are a counted hold)."""
        self.n_in += 1
        reasons: list[str] = []
        p_in, v_in, yaw_in = sp.position, sp.velocity, sp.yaw_deg
        finite = bool(np.all(np.isfinite(p_in)) and np.all(np.isfinite(v_in))
                      and math.isfinite(yaw_in))
        if self._prev_t is None:
            if finite:
                self.reset(p_in, yaw_in, sp.t_ns)
            elif self._hold is not None:
                self.reset(self._hold, self._hold_yaw, sp.t_ns)
            else:
                raise RuntimeError("SetpointLimiter has no state to hold: call reset() first")
        assert self._prev_t is not None
        if not finite:
            reasons.append("nan")
            p_in, v_in, yaw_in = self._prev_p, np.zeros(3), self._prev_yaw
        dt = (sp.t_ns - self._prev_t) / NS_PER_S
        if dt <= 0:
            reasons.append("time")
            return self._emit(max(sp.t_ns, self._prev_t), self._prev_p, self._prev_v,
                              self._prev_yaw, reasons, changed=True)
        lim = self.limits
        a_dt = lim.a_max * dt * (1 + _REL_TOL)

        # position: fence and braking boxes (clip), then the step limit (scale)
        lo, hi = self._position_box(dt)
        p_t = np.clip(p_in, lo, hi)
        if not self.geofence.contains(p_in):
            reasons.append("geofence")
        step = p_t - self._prev_p
        n = float(np.linalg.norm(step))
        s = 1.0
        if n > lim.v_max * dt * (1 + _REL_TOL):
            s = lim.v_max * dt / n
        if abs(step[2]) * s > lim.vz_max * dt * (1 + _REL_TOL):
            s = lim.vz_max * dt / abs(step[2])
        if s < 1.0:
            reasons.append("step")
        p_out = self._prev_p + s * step

        # velocity: speed set and braking box (clip), then the acceleration ball
        v_c = np.clip(v_in, -_VEL_CAP, _VEL_CAP)
        v_t = self._speed_clip(v_c)
        if not np.allclose(v_t, v_in, rtol=_REL_TOL, atol=1e-12):
            reasons.append("speed")
        b_lo, b_hi = self._brake_bounds(p_out)
        v_b = np.clip(v_t, b_lo, b_hi)
        if not np.array_equal(v_b, v_t) and "geofence" not in reasons:
            reasons.append("geofence")
        v_star = np.clip(self._prev_v, b_lo, b_hi)  # feasible by construction of p_out
        v_out = v_star + self._ball_fraction(v_star - self._prev_v, v_b - v_star, a_dt) * (
            v_b - v_star)
        if float(np.linalg.norm(v_b - self._prev_v)) > a_dt:
            reasons.append("accel")

        # yaw rate
        d_yaw = wrap_deg(yaw_in - self._prev_yaw)
        max_d = lim.yaw_rate_max * dt
        if abs(d_yaw) > max_d * (1 + _REL_TOL):
            reasons.append("yaw_rate")
            d_yaw = math.copysign(max_d, d_yaw)
        yaw_out = wrap_deg(self._prev_yaw + d_yaw)

        changed = bool(reasons) or not (
            np.allclose(p_out, sp.position) and np.allclose(v_out, sp.velocity))
        self._prev_p, self._prev_v, self._prev_yaw, self._prev_t = p_out, v_out, yaw_out, sp.t_ns
        return self._emit(sp.t_ns, p_out, v_out, yaw_out, reasons, changed)

    @staticmethod
    def _ball_fraction(w: np.ndarray, d: np.ndarray, r: float) -> float:
        """Largest s in [0, 1] with |w + s d| <= r, given |w| <= r."""
        dd = float(d @ d)
        if dd == 0.0 or float((w + d) @ (w + d)) <= r * r:
            return 1.0
        wd = float(w @ d)
        disc = max(wd * wd - dd * (float(w @ w) - r * r), 0.0)
        return min(max((-wd + math.sqrt(disc)) / dd, 0.0), 1.0)

    def _emit(self, t_ns: int, p: np.ndarray, v: np.ndarray, yaw: float,
              reasons: list[str], changed: bool) -> LimitedSetpoint:
        self.counts.update(reasons)
        if changed:
            self.n_limited += 1
        out = LimitedSetpoint(int(t_ns), _ro(p), _ro(v), float(yaw), changed, tuple(reasons),
                              _ISSUED_BY_LIMITER)
        self.last = out
        return out
