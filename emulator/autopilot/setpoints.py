"""SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT decoding into an absolute LOCAL_NED target.

Every ``type_mask`` combination of position, velocity, acceleration, yaw and yaw rate is
honoured per axis. Frames: LOCAL_NED (absolute), LOCAL_OFFSET_NED (offset from the current
position), BODY_NED / BODY_OFFSET_NED (offset and vectors rotated by the current heading;
ArduPilot also takes yaw as relative there); GLOBAL_INT frames are converted through the
geodetic origin. Non-finite or absurd values make the whole message invalid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from emulator.autopilot.geo import geodetic_to_enu
from emulator.autopilot.kinematics import Demand, State, wrap_pi
from emulator.autopilot.mav import mavlink

M = mavlink
POS_BITS = (1, 2, 4)
VEL_BITS = (8, 16, 32)
ACC_BITS = (64, 128, 256)
YAW_IGNORE = 1024
YAW_RATE_IGNORE = 2048
MAX_POS_M = 1e5
MAX_VEL_M_S = 100.0
MAX_ACC_M_S2 = 100.0
MAX_YAW_RATE = 20.0
_BODY = {M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED}
_OFFSET = {M.MAV_FRAME_LOCAL_OFFSET_NED} | _BODY
_GLOBAL_AMSL = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT}
_GLOBAL_REL = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
               M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}

Vec = list[float | None]


class InvalidSetpoint(ValueError):
    """The message cannot be used (bad frame, non-finite or out-of-range field)."""


@dataclass(kw_only=True)
class Target:
    """An external target in LOCAL_NED (absolute), stamped with the vehicle clock (ns)."""

    t_ns: int
    type_mask: int
    pos: Vec
    vel: Vec
    acc: Vec
    yaw: float | None
    yaw_rate: float | None

    @property
    def is_rate_target(self) -> bool:
        """Velocity/acceleration only (no position): expires after GUID_TIMEOUT."""
        return all(p is None for p in self.pos) and any(
            v is not None for v in (*self.vel, *self.acc))

    @property
    def empty(self) -> bool:
        return all(x is None for x in (*self.pos, *self.vel, *self.acc, self.yaw,
                                       self.yaw_rate))

    def demand(self) -> Demand:
        return Demand(pos=list(self.pos), vel=list(self.vel), acc=list(self.acc),
                      yaw=self.yaw, yaw_rate=self.yaw_rate)

    def echo(self) -> tuple:
        """Fields of POSITION_TARGET_LOCAL_NED after time_boot_ms (frame LOCAL_NED)."""
        z = [0.0 if x is None else x for x in (*self.pos, *self.vel, *self.acc)]
        return (M.MAV_FRAME_LOCAL_NED, self.type_mask, *z, self.yaw or 0.0,
                self.yaw_rate or 0.0)


def _pick(mask: int, bits: tuple[int, int, int], values: tuple[float, float, float],
          limit: float) -> Vec:
    out: Vec = []
    for b, v in zip(bits, values, strict=True):
        if mask & b:
            out.append(None)
        elif not (math.isfinite(v) and abs(v) <= limit):
            raise InvalidSetpoint(f"field out of range: {v}")
        else:
            out.append(float(v))
    return out


def _rotate(vec: Vec, yaw: float) -> Vec:
    """Body (forward, right, down) -> NED by heading ``yaw``; z passes through."""
    if vec[0] is None and vec[1] is None:
        return vec
    x, y = vec[0] or 0.0, vec[1] or 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    return [c * x - s * y, s * x + c * y, vec[2]]


def _yaw_fields(m, mask: int) -> tuple[float | None, float | None]:
    yaw = None if mask & YAW_IGNORE else float(m.yaw)
    rate = None if mask & YAW_RATE_IGNORE else float(m.yaw_rate)
    if yaw is not None and not (math.isfinite(yaw) and abs(yaw) <= 10.0):
        raise InvalidSetpoint(f"yaw out of range: {yaw}")
    if rate is not None and not (math.isfinite(rate) and abs(rate) <= MAX_YAW_RATE):
        raise InvalidSetpoint(f"yaw rate out of range: {rate}")
    return yaw, rate


def from_local_ned(m, state: State, frames: frozenset[int], relative_body_yaw: bool,
                   now_ns: int) -> Target:
    """Decode SET_POSITION_TARGET_LOCAL_NED; raises InvalidSetpoint."""
    frame = int(m.coordinate_frame)
    if frame not in frames:
        raise InvalidSetpoint(f"unsupported frame {frame}")
    mask = int(m.type_mask)
    pos = _pick(mask, POS_BITS, (m.x, m.y, m.z), MAX_POS_M)
    vel = _pick(mask, VEL_BITS, (m.vx, m.vy, m.vz), MAX_VEL_M_S)
    acc = _pick(mask, ACC_BITS, (m.afx, m.afy, m.afz), MAX_ACC_M_S2)
    yaw, rate = _yaw_fields(m, mask)
    if frame in _BODY:
        pos, vel, acc = (_rotate(pos, state.yaw), _rotate(vel, state.yaw),
                         _rotate(acc, state.yaw))
        if yaw is not None and relative_body_yaw:
            yaw = wrap_pi(state.yaw + yaw)
    if frame in _OFFSET:
        pos = [None if p is None else p + state.pos[i] for i, p in enumerate(pos)]
    return Target(t_ns=now_ns, type_mask=mask, pos=pos, vel=vel, acc=acc, yaw=yaw,
                  yaw_rate=rate)


def from_global_int(m, origin: tuple[float, float, float], home_enu: tuple[float, float, float],
                    now_ns: int) -> Target:
    """Decode SET_POSITION_TARGET_GLOBAL_INT into LOCAL_NED; raises InvalidSetpoint."""
    frame = int(m.coordinate_frame)
    if frame not in _GLOBAL_AMSL | _GLOBAL_REL:
        raise InvalidSetpoint(f"unsupported frame {frame}")
    mask = int(m.type_mask)
    lat, lon = m.lat_int / 1e7, m.lon_int / 1e7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise InvalidSetpoint("latitude/longitude out of range")
    alt_up = m.alt if frame in _GLOBAL_REL else m.alt - (origin[2] + home_enu[2])
    if not mask & POS_BITS[2] and not math.isfinite(alt_up):
        raise InvalidSetpoint("altitude not finite")
    e, n, _ = geodetic_to_enu(origin, lat, lon, origin[2])
    local = (n - home_enu[1], e - home_enu[0], -alt_up)
    pos = _pick(mask, POS_BITS, local, MAX_POS_M)
    vel = _pick(mask, VEL_BITS, (m.vx, m.vy, m.vz), MAX_VEL_M_S)
    acc = _pick(mask, ACC_BITS, (m.afx, m.afy, m.afz), MAX_ACC_M_S2)
    yaw, rate = _yaw_fields(m, mask)
    return Target(t_ns=now_ns, type_mask=mask, pos=pos, vel=vel, acc=acc, yaw=yaw,
                  yaw_rate=rate)
