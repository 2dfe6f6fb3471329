"""ArduCopter: the mode number is custom_mode, flown in GUIDED with the autopilot's takeoff.

The start sequence writes the speed limits, switches to GUIDED, arms and sends
MAV_CMD_NAV_TAKEOFF (height above home); the autopilot climbs on its own. Nothing is
streamed while a pilot flies another mode (:meth:`ArduCopterFlavor.pilot_flies`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mav

from fp_flight.vehicle.flavors.base import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Flavor, mode_number
from fp_flight.vehicle.state import Phase

if TYPE_CHECKING:
    from fp_flight.vehicle.flight import Flight

MAV_AUTOPILOT_ARDUPILOTMEGA = 3

COPTER_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER",
                6: "RTL", 7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP",
                15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB",
                20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW",
                24: "ZIGZAG", 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL"}


class ArduCopterFlavor(Flavor):
    """ArduPilot's ArduCopter."""

    name = "ardupilot"
    autopilot = MAV_AUTOPILOT_ARDUPILOTMEGA
    control_mode = "GUIDED"
    land_mode = "LAND"
    rtl_mode = "RTL"

    def mode_name(self, custom_mode: int) -> str:
        return COPTER_MODES.get(custom_mode, f"MODE{custom_mode}")

    def set_mode_params(self, mode: str) -> tuple[float, float, float]:
        return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(mode_number(COPTER_MODES, mode)), 0.0

    def speed_params(self, limits: tuple[float, float, float]) -> dict[str, float]:
        """WPNAV_* in cm/s and cm/s^2; accelerations at least 50 cm/s^2."""
        v, a, vz = (float(x) for x in limits)
        return {"WPNAV_SPEED": 100 * v, "WPNAV_SPEED_UP": 100 * vz, "WPNAV_SPEED_DN": 100 * vz,
                "WPNAV_ACCEL": max(100 * a, 50.0), "WPNAV_ACCEL_Z": max(100 * a, 50.0)}

    def preflight(self, flight: Flight, now: int) -> Phase | None:
        """Write the limits, then GUIDED, arm, and NAV_TAKEOFF until it is accepted (READY
        at once if already airborne)."""
        st = flight.state
        airborne = st.armed and not st.landed
        if not flight.params.sync(now):
            return None
        if st.mode != self.control_mode:
            if not airborne:
                flight.ground_z = float(st.position[2])
            self.request_mode(flight, self.control_mode, now)
        elif not st.armed:
            flight.commands.ensure(mav.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), now)
        elif airborne:
            flight.offboard.hold(st.position, st.yaw_deg)
            return Phase.READY
        else:
            alt = flight.ground_z + flight.config.takeoff_altitude - flight.frame.home_enu[2]
            # math.nan, the one object: tuples compare items by identity first, so the retry
            # sees the same params (a fresh float("nan") would re-send every tick)
            cmd = flight.commands.ensure(mav.MAV_CMD_NAV_TAKEOFF,
                                         (0, 0, 0, math.nan, 0, 0, alt), now)
            if cmd.result == mav.MAV_RESULT_ACCEPTED:
                return Phase.TAKEOFF
        return None

    def climb(self, flight: Flight, now: int) -> None:
        """Nothing to send: the autopilot flies MAV_CMD_NAV_TAKEOFF on its own."""

    def pilot_flies(self, flight: Flight, now: int) -> None:
        """Nothing to send. GUIDED needs no setpoint stream to be entered (ModeGuided::init
        holds where the vehicle is), and ArduCopter drops SET_POSITION_TARGET_LOCAL_NED only
        while ``!copter.flightmode->in_guided_mode()`` (ArduCopter/GCS_MAVLink_Copter.cpp,
        handle_message_set_position_target_local_ned). in_guided_mode() is also true in
        AUTO while a NAV_GUIDED_ENABLE item or a NAV_SCRIPT_TIME runs (ModeAuto in
        ArduCopter/mode.h): a stream there would be flown in the middle of the pilot's
        mission."""


ARDUCOPTER = ArduCopterFlavor()
