"""ArduCopter flavour: mode numbers, parameters (cm-based units), limits, defaults."""

from __future__ import annotations

import math

from emulator.autopilot.flavors.base import FlavorRules, ModeSpec
from emulator.autopilot.kinematics import Limits
from emulator.autopilot.mav import mavlink
from emulator.autopilot.params import ARDUCOPTER_PARAMS, ParamStore

_F = mavlink
_CUSTOM = _F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_STAB = _CUSTOM | _F.MAV_MODE_FLAG_STABILIZE_ENABLED | _F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
_GUIDED = _STAB | _F.MAV_MODE_FLAG_GUIDED_ENABLED
_AUTO = _GUIDED | _F.MAV_MODE_FLAG_AUTO_ENABLED

STABILIZE, ACRO, ALT_HOLD, AUTO, GUIDED, LOITER, RTL, LAND, POSHOLD, BRAKE, SMART_RTL = (
    0, 1, 2, 3, 4, 5, 6, 9, 16, 17, 21)


class ArduCopterRules(FlavorRules):
    name = "ardupilot"
    autopilot = _F.MAV_AUTOPILOT_ARDUPILOTMEGA
    modes = (
        ModeSpec("STABILIZE", STABILIZE, "hold", _STAB, needs_pilot=True),
        ModeSpec("ACRO", ACRO, "hold", _STAB, needs_pilot=True),
        ModeSpec("ALT_HOLD", ALT_HOLD, "hold", _STAB, needs_pilot=True),
        ModeSpec("AUTO", AUTO, "mission", _AUTO, armable=False),
        ModeSpec("GUIDED", GUIDED, "guided", _GUIDED),
        ModeSpec("LOITER", LOITER, "hold", _STAB, needs_pilot=True),
        ModeSpec("RTL", RTL, "rtl", _AUTO, armable=False),
        ModeSpec("LAND", LAND, "land", _AUTO, armable=False),
        ModeSpec("POSHOLD", POSHOLD, "hold", _STAB, needs_pilot=True),
        ModeSpec("BRAKE", BRAKE, "hold", _GUIDED, armable=False),
        ModeSpec("SMART_RTL", SMART_RTL, "rtl", _AUTO, armable=False),
    )
    initial_mode = "STABILIZE"
    params = ARDUCOPTER_PARAMS
    bytewise_params = False
    default_rates_hz = {
        "SYS_STATUS": 2.0, "EXTENDED_SYS_STATE": 2.0, "ATTITUDE": 4.0,
        "LOCAL_POSITION_NED": 4.0, "GLOBAL_POSITION_INT": 4.0, "GPS_RAW_INT": 2.0,
        "BATTERY_STATUS": 2.0, "VFR_HUD": 4.0, "POSITION_TARGET_LOCAL_NED": 4.0,
        "SYSTEM_TIME": 1.0, "HOME_POSITION": 0.2,
    }
    capabilities = (
        _F.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | _F.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        | _F.MAV_PROTOCOL_CAPABILITY_MISSION_INT | _F.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | _F.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | _F.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | _F.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        | _F.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | _F.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | _F.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
    flight_sw_version = (4 << 24) | (5 << 16) | (0 << 8) | 255  # ArduCopter 4.5.0 official
    denied_result = _F.MAV_RESULT_FAILED
    arm_statustext_prefix = "PreArm: "
    set_position_frames = frozenset({_F.MAV_FRAME_LOCAL_NED, _F.MAV_FRAME_LOCAL_OFFSET_NED,
                                     _F.MAV_FRAME_BODY_NED, _F.MAV_FRAME_BODY_OFFSET_NED})
    battery_capacity_param = "BATT_CAPACITY"
    base_port = 5760
    port_stride = 10
    transport = "tcp"
    # streams per REQUEST_DATA_STREAM stream id (MAV_DATA_STREAM_*)
    data_streams = {
        _F.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE",
                                             "POSITION_TARGET_LOCAL_NED"),
        _F.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
        _F.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
        _F.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
        _F.MAV_DATA_STREAM_EXTRA3: ("BATTERY_STATUS", "SYSTEM_TIME"),
    }

    def decode_set_mode(self, base_mode: float, p2: float, p3: float) -> ModeSpec | None:
        if not (math.isfinite(base_mode) and math.isfinite(p2)):
            return None
        if not int(base_mode) & _CUSTOM:
            return None
        return self.by_custom.get(int(p2))

    def limits(self, params: ParamStore, behaviour: str) -> Limits:
        vxy = params["WPNAV_SPEED"] / 100.0
        if behaviour == "rtl" and params["RTL_SPEED"] > 0:
            vxy = params["RTL_SPEED"] / 100.0
        return Limits(
            vxy=vxy, vz_up=params["WPNAV_SPEED_UP"] / 100.0,
            vz_dn=params["WPNAV_SPEED_DN"] / 100.0, acc_xy=params["WPNAV_ACCEL"] / 100.0,
            acc_up=params["WPNAV_ACCEL_Z"] / 100.0, acc_dn=params["WPNAV_ACCEL_Z"] / 100.0,
            yaw_rate=math.radians(params["ATC_SLEW_YAW"] / 100.0),
            kp_xy=params["PSC_POSXY_P"], kp_z=params["PSC_POSZ_P"])

    def takeoff_speed(self, params: ParamStore) -> float:
        return min(params["PILOT_SPEED_UP"], params["WPNAV_SPEED_UP"]) / 100.0

    def land_speed(self, params: ParamStore) -> float:
        return params["LAND_SPEED"] / 100.0

    def rtl_altitude(self, params: ParamStore) -> float:
        return params["RTL_ALT"] / 100.0

    def cruise_speed(self, params: ParamStore) -> float:
        return params["WPNAV_SPEED"] / 100.0

    def auto_disarm_s(self, params: ParamStore, behaviour: str, took_off: bool) -> float:
        if took_off and behaviour in ("land", "rtl"):
            return 1.0  # LAND disarms once the land detector is sure
        return params["DISARM_DELAY"]
