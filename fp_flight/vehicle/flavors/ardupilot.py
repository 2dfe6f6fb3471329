"""ArduCopter: the mode number is custom_mode, flown in GUIDED with the autopilot's takeoff.

The start sequence writes the speed limits, switches to GUIDED, arms and sends
MAV_CMD_NAV_TAKEOFF (height above home); the autopilot climbs on its own.
"""

from __future__ import annotations

from fp_flight.vehicle.flavors.base import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Flavor, mode_number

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


ARDUCOPTER = ArduCopterFlavor()
