"""PX4 flavour: modes (main/sub in custom_mode), parameters, limits, defaults."""

from __future__ import annotations

import math

from emulator.autopilot.flavors.base import FlavorRules, ModeSpec
from emulator.autopilot.kinematics import Limits
from emulator.autopilot.mav import mavlink
from emulator.autopilot.params import PX4_PARAMS, ParamStore

_F = mavlink
_CUSTOM = _F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_MANUAL = _CUSTOM | _F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | _F.MAV_MODE_FLAG_STABILIZE_ENABLED
_AUTO = (_CUSTOM | _F.MAV_MODE_FLAG_AUTO_ENABLED | _F.MAV_MODE_FLAG_GUIDED_ENABLED
         | _F.MAV_MODE_FLAG_STABILIZE_ENABLED)

MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = (
    1, 2, 3, 4, 5, 6, 7)
SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 2, 3, 4, 5, 6


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's HEARTBEAT.custom_mode: main mode in byte 2, sub mode in byte 3."""
    return (main << 16) | (sub << 24)


class PX4Rules(FlavorRules):
    name = "px4"
    autopilot = _F.MAV_AUTOPILOT_PX4
    modes = (
        ModeSpec("MANUAL", px4_custom_mode(MAIN_MANUAL), "hold", _MANUAL, needs_pilot=True),
        ModeSpec("ALTCTL", px4_custom_mode(MAIN_ALTCTL), "hold", _MANUAL, needs_pilot=True),
        ModeSpec("POSCTL", px4_custom_mode(MAIN_POSCTL), "hold", _MANUAL, needs_pilot=True),
        ModeSpec("ACRO", px4_custom_mode(MAIN_ACRO), "hold", _MANUAL, needs_pilot=True),
        ModeSpec("STABILIZED", px4_custom_mode(MAIN_STABILIZED), "hold", _MANUAL,
                 needs_pilot=True),
        ModeSpec("AUTO.TAKEOFF", px4_custom_mode(MAIN_AUTO, SUB_TAKEOFF), "takeoff", _AUTO),
        ModeSpec("AUTO.LOITER", px4_custom_mode(MAIN_AUTO, SUB_LOITER), "hold", _AUTO),
        ModeSpec("AUTO.MISSION", px4_custom_mode(MAIN_AUTO, SUB_MISSION), "mission", _AUTO),
        ModeSpec("AUTO.RTL", px4_custom_mode(MAIN_AUTO, SUB_RTL), "rtl", _AUTO, armable=False),
        ModeSpec("AUTO.LAND", px4_custom_mode(MAIN_AUTO, SUB_LAND), "land", _AUTO),
        ModeSpec("OFFBOARD", px4_custom_mode(MAIN_OFFBOARD), "offboard", _AUTO),
    )
    initial_mode = "AUTO.LOITER"
    params = PX4_PARAMS
    bytewise_params = True
    default_rates_hz = {
        "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 1.0, "ATTITUDE": 10.0,
        "ATTITUDE_QUATERNION": 10.0, "LOCAL_POSITION_NED": 10.0, "GLOBAL_POSITION_INT": 10.0,
        "GPS_RAW_INT": 1.0, "BATTERY_STATUS": 1.0, "HOME_POSITION": 0.5, "ALTITUDE": 1.0,
        "VFR_HUD": 4.0, "POSITION_TARGET_LOCAL_NED": 10.0, "SYSTEM_TIME": 1.0,
    }
    capabilities = (
        _F.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | _F.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        | _F.MAV_PROTOCOL_CAPABILITY_MISSION_INT | _F.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | _F.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | _F.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | _F.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | _F.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | _F.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
    flight_sw_version = (1 << 24) | (14 << 16) | (0 << 8) | 255  # v1.14.0 official
    denied_result = _F.MAV_RESULT_TEMPORARILY_REJECTED
    arm_statustext_prefix = "Arming denied: "
    set_position_frames = frozenset({_F.MAV_FRAME_LOCAL_NED, _F.MAV_FRAME_BODY_NED})
    battery_capacity_param = "BAT1_CAPACITY"
    base_port = 14540
    port_stride = 1
    transport = "udp"

    def decode_set_mode(self, base_mode: float, p2: float, p3: float) -> ModeSpec | None:
        if not math.isfinite(base_mode) or not int(base_mode) & _CUSTOM:
            return None
        if not (math.isfinite(p2) and math.isfinite(p3)):
            return None
        main, sub = int(p2), int(p3)
        if main != MAIN_AUTO:
            sub = 0
        return self.by_custom.get(px4_custom_mode(main, sub))

    def limits(self, params: ParamStore, behaviour: str) -> Limits:
        vxy = params["MPC_XY_VEL_MAX"]
        if behaviour in ("rtl", "hold"):
            vxy = min(vxy, params["MPC_XY_CRUISE"])
        return Limits(
            vxy=vxy, vz_up=params["MPC_Z_VEL_MAX_UP"], vz_dn=params["MPC_Z_VEL_MAX_DN"],
            acc_xy=params["MPC_ACC_HOR"], acc_up=params["MPC_ACC_UP_MAX"],
            acc_dn=params["MPC_ACC_DOWN_MAX"],
            yaw_rate=math.radians(params["MPC_YAWRAUTO_MAX"]),
            kp_xy=params["MPC_XY_P"], kp_z=params["MPC_Z_P"])

    def takeoff_speed(self, params: ParamStore) -> float:
        return min(params["MPC_TKO_SPEED"], params["MPC_Z_VEL_MAX_UP"])

    def land_speed(self, params: ParamStore) -> float:
        return params["MPC_LAND_SPEED"]

    def rtl_altitude(self, params: ParamStore) -> float:
        return params["RTL_RETURN_ALT"]

    def cruise_speed(self, params: ParamStore) -> float:
        return params["MPC_XY_CRUISE"]

    def auto_disarm_s(self, params: ParamStore, behaviour: str, took_off: bool) -> float:
        return params["COM_DISARM_LAND"] if took_off else params["COM_DISARM_PRFLT"]
