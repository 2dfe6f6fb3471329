"""The setpoint stream to the autopilot (PX4 OFFBOARD, ArduCopter GUIDED).

:class:`Offboard` sends SET_POSITION_TARGET_LOCAL_NED (position + velocity + yaw) from
world-ENU targets (m, m/s, deg) converted through the vehicle's
:class:`~fp_flight.vehicle.frames.LocalFrame`, at most once per ``setpoint_period_s``
for its own hold stream. It keeps the hold (the last commanded position and yaw) that
the link streams while the caller is silent, the link is lost, or PX4 warms up OFFBOARD.
"""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from fp_flight.clock import NS_PER_S
from fp_flight.control.limiter import LimitedSetpoint
from fp_flight.vehicle.channel import MavChannel
from fp_flight.vehicle.config import LinkConfig
from fp_flight.vehicle.frames import LocalFrame, enu_to_ned_vector, enu_yaw_to_ned_rad

# position + velocity + yaw; acceleration and yaw rate ignored
TYPE_MASK_POS_VEL_YAW = (
    mav.POSITION_TARGET_TYPEMASK_AX_IGNORE | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)


class Offboard:
    """Setpoints out; ``hold_p`` (world ENU, m) / ``hold_yaw`` (deg) is what a hold streams."""

    def __init__(self, channel: MavChannel, frame: LocalFrame, config: LinkConfig) -> None:
        self.channel = channel
        self.frame = frame
        self.config = config
        self.hold_p = np.array(config.start_enu, float)
        self.hold_yaw = float(config.start_yaw_deg)
        self.last_target_p = np.array(config.start_enu, float)
        """The position of the last setpoint sent (world ENU, m)."""
        self._last_sp_tx: int | None = None
        self._last_user_sp: int | None = None

    def hold(self, p_enu: np.ndarray, yaw_deg: float) -> None:
        """Hold here from now on (world ENU, m; deg)."""
        self.hold_p = np.array(p_enu, float)
        self.hold_yaw = yaw_deg

    def send(self, sp: LimitedSetpoint) -> None:
        """The caller's setpoint: sent now, and held if the caller falls silent."""
        self.hold(sp.position, sp.yaw_deg)
        self._last_user_sp = self.channel.clock.now_ns()
        self.send_target(sp.position, sp.velocity, sp.yaw_deg)

    def agent_stalled(self, now: int) -> bool:
        """No setpoint from the caller for two periods: we keep the stream alive."""
        return (self._last_user_sp is None
                or now - self._last_user_sp > 2 * self.config.setpoint_period_s * NS_PER_S)

    def due(self, now: int) -> bool:
        """A setpoint period has passed since the last one went out."""
        return (self._last_sp_tx is None
                or now - self._last_sp_tx >= self.config.setpoint_period_s * NS_PER_S * 0.999)

    def stream_hold(self, now: int) -> None:
        """Keep the autopilot's setpoint stream alive: hold the last commanded position."""
        if self.due(now):
            self.send_target(self.hold_p, np.zeros(3), self.hold_yaw)

    def send_target(self, p_enu: np.ndarray, v_enu: np.ndarray, yaw_deg: float) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED: world ENU position (m), velocity (m/s), yaw
        (deg) -> LOCAL_NED, stamped with the link's clock (ms, wrapping at 2^32)."""
        target = self.channel.target_system
        now = self.channel.clock.now_ns()
        p = self.frame.to_ned(p_enu)
        v = enu_to_ned_vector(v_enu)
        self._last_sp_tx = now
        self.last_target_p = np.array(p_enu, float)
        self.channel.stats.setpoints_sent += 1
        self.channel.send(self.channel.mav.set_position_target_local_ned_encode(
            (now // 1_000_000) & 0xFFFFFFFF, target, self.channel.target_component,
            mav.MAV_FRAME_LOCAL_NED, TYPE_MASK_POS_VEL_YAW,
            float(p[0]), float(p[1]), float(p[2]), float(v[0]), float(v[1]), float(v[2]),
            0.0, 0.0, 0.0, enu_yaw_to_ned_rad(yaw_deg), 0.0))
