"""The autopilot's telemetry -> :class:`~fp_flight.vehicle.state.VehicleState` (world ENU).

:class:`Telemetry` holds one handler per message type (:attr:`Telemetry.handlers`:
HEARTBEAT, LOCAL_POSITION_NED, ATTITUDE, EXTENDED_SYS_STATE, STATUSTEXT), each turning the
autopilot's NED message into the world-ENU state (m, m/s, deg) through the vehicle's
:class:`~fp_flight.vehicle.frames.LocalFrame`. Non-finite telemetry is dropped and counted
in ``bad_messages``; the last good state stays. It also asks the autopilot for the
streams it needs (MAV_CMD_SET_MESSAGE_INTERVAL).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from fp_flight.vehicle.channel import MavChannel
from fp_flight.vehicle.flavors.base import Flavor
from fp_flight.vehicle.frames import LocalFrame, ned_to_enu_vector, ned_yaw_rad_to_enu_deg

Handler = Callable[[Any, int], None]
"""A message handler: (pymavlink message, receive time ns)."""


class Telemetry:
    """Parses the autopilot's messages into ``channel.state``; ``flavor`` names its modes."""

    def __init__(self, channel: MavChannel, frame: LocalFrame) -> None:
        self.channel = channel
        self.state = channel.state
        self.frame = frame
        self.flavor: Flavor | None = None
        self.last_heartbeat_ns: int | None = None
        self.control_mode_seen = False
        """Whether the autopilot was ever seen in the flavour's control mode."""
        self.landed_state = mav.MAV_LANDED_STATE_UNDEFINED
        self.rates_requested = False
        self.last_alert: tuple[int, str] | None = None
        """(link clock ns, text) of the last STATUSTEXT of severity WARNING or worse."""
        self.handlers: dict[str, Handler] = {
            "HEARTBEAT": self._on_heartbeat,
            "LOCAL_POSITION_NED": self._on_local_position_ned,
            "ATTITUDE": self._on_attitude,
            "EXTENDED_SYS_STATE": self._on_extended_sys_state,
            "STATUSTEXT": self._on_statustext,
        }

    def is_landed(self, ground_z: float) -> bool:
        """The autopilot's landed state; without one, within 0.1 m of ``ground_z`` (ENU m)."""
        if self.landed_state == mav.MAV_LANDED_STATE_ON_GROUND:
            return True
        if self.landed_state in (mav.MAV_LANDED_STATE_IN_AIR, mav.MAV_LANDED_STATE_TAKEOFF,
                                 mav.MAV_LANDED_STATE_LANDING):
            return False
        return bool(self.state.position[2] - ground_z < 0.1)

    def request_rates(self, telemetry_hz: float) -> None:
        """Ask for position and attitude at ``telemetry_hz`` and the landed state at 5 Hz."""
        interval_us = 1e6 / telemetry_hz
        for msg_id, us in ((mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, interval_us),
                           (mav.MAVLINK_MSG_ID_ATTITUDE, interval_us),
                           (mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2e5)):
            self.channel.command_long(mav.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, us))
        self.rates_requested = True

    def _on_heartbeat(self, msg: Any, now: int) -> None:
        assert self.flavor is not None
        self.last_heartbeat_ns = now
        self.state.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        mode = self.flavor.mode_name(msg.custom_mode)
        if mode != self.state.mode and self.state.mode:
            self.channel.event("info", f"mode {self.state.mode} -> {mode}")
        self.state.mode = mode
        if mode == self.flavor.control_mode:
            self.control_mode_seen = True

    def _on_local_position_ned(self, msg: Any, now: int) -> None:
        p = np.array([msg.x, msg.y, msg.z])
        v = np.array([msg.vx, msg.vy, msg.vz])
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
            self.channel.stats.bad_messages += 1  # out-of-range telemetry: keep the last good
            return
        self.state.position = self.frame.to_enu(p)
        self.state.velocity = ned_to_enu_vector(v)

    def _on_attitude(self, msg: Any, now: int) -> None:
        """Yaw (ENU deg), roll and pitch (deg; MAVLink's signs: right side down, nose up
        positive; the same about the body's x and y in FRD as in FLU up to pitch's sign)."""
        if not (math.isfinite(msg.yaw) and math.isfinite(msg.roll) and math.isfinite(msg.pitch)):
            self.channel.stats.bad_messages += 1
            return
        self.state.yaw_deg = ned_yaw_rad_to_enu_deg(msg.yaw)
        self.state.roll_deg = math.degrees(msg.roll)
        self.state.pitch_deg = math.degrees(msg.pitch)

    def _on_extended_sys_state(self, msg: Any, now: int) -> None:
        self.landed_state = msg.landed_state

    def _on_statustext(self, msg: Any, now: int) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        text = text.rstrip(chr(0))
        level = "error" if msg.severity <= mav.MAV_SEVERITY_ERROR else "info"
        if msg.severity <= mav.MAV_SEVERITY_WARNING:
            self.last_alert = (now, text)
        self.channel.event(level, f"autopilot: {text}")
