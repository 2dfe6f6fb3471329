"""Autopilot flavours: how PX4 and ArduCopter name their modes and how to request them.

PX4 packs its mode into HEARTBEAT.custom_mode as main mode (bits 16-23) and sub mode
(bits 24-31); it is flown in OFFBOARD. ArduCopter's custom_mode is the mode number; it is
flown in GUIDED. Mode changes go out as MAV_CMD_DO_SET_MODE with
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

FlavorName = Literal["px4", "ardupilot"]

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1

PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
            7: "STABILIZED", 8: "RATTITUDE", 9: "SIMPLE", 10: "TERMINATION"}
PX4_AUTO_SUB = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND",
                7: "RTGS", 8: "FOLLOW_TARGET", 9: "PRECLAND", 10: "VTOL_TAKEOFF"}
COPTER_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER",
                6: "RTL", 7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP",
                15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB",
                20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW",
                24: "ZIGZAG", 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL"}


@dataclass(frozen=True)
class Flavor:
    """Mode vocabulary of one autopilot family."""

    name: FlavorName
    control_mode: str  # the mode we fly in
    land_mode: str
    rtl_mode: str
    failsafe_modes: tuple[str, ...] = ()  # where the autopilot goes when our stream stops

    def mode_name(self, custom_mode: int) -> str:
        """HEARTBEAT.custom_mode -> a name like ``OFFBOARD``, ``AUTO.LOITER``, ``GUIDED``."""
        if self.name == "px4":
            main = (custom_mode >> 16) & 0xFF
            sub = (custom_mode >> 24) & 0xFF
            name = PX4_MAIN.get(main, f"MAIN{main}")
            if main == 4:
                name += "." + PX4_AUTO_SUB.get(sub, f"SUB{sub}")
            return name
        return COPTER_MODES.get(custom_mode, f"MODE{custom_mode}")

    def set_mode_params(self, mode: str) -> tuple[float, float, float]:
        """(param1, param2, param3) of MAV_CMD_DO_SET_MODE for a mode name."""
        if self.name == "px4":
            main_name, _, sub_name = mode.partition(".")
            main = _key(PX4_MAIN, main_name)
            sub = _key(PX4_AUTO_SUB, sub_name) if sub_name else 0
            return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)
        return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(_key(COPTER_MODES, mode)), 0.0


def _key(table: dict[int, str], name: str) -> int:
    for k, v in table.items():
        if v == name:
            return k
    raise ValueError(f"unknown mode {name!r}")


PX4 = Flavor("px4", control_mode="OFFBOARD", land_mode="AUTO.LAND", rtl_mode="AUTO.RTL",
             failsafe_modes=("AUTO.LOITER",))
ARDUCOPTER = Flavor("ardupilot", control_mode="GUIDED", land_mode="LAND", rtl_mode="RTL")


def flavor_from_heartbeat(autopilot: int) -> Flavor | None:
    """The flavour a HEARTBEAT.autopilot value names, or None for non-autopilots."""
    if autopilot == MAV_AUTOPILOT_PX4:
        return PX4
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ARDUCOPTER
    return None
