"""Wire-level details: the fast frame packer matches pymavlink byte for byte, parameter
encodings per flavour, PX4 custom_mode layout, geodetic round trip, legacy SET_MODE."""

from __future__ import annotations

import math
import struct

import pytest

from emulator.autopilot.flavors.px4 import px4_custom_mode
from emulator.autopilot.geo import enu_to_geodetic, geodetic_to_enu
from emulator.autopilot.mav import FrameSink, mavlink, new_mavlink, pack_unsigned
from emulator.autopilot.params import ARDUCOPTER_PARAMS, PX4_PARAMS, ParamStore

M = mavlink


@pytest.mark.parametrize("make", [
    lambda: M.MAVLink_heartbeat_message(2, 12, 217, 6 << 16, 4, 3),
    lambda: M.MAVLink_local_position_ned_message(123, 1.5, -2.0, -3.0, 0.1, 0.0, 0.0),
    lambda: M.MAVLink_statustext_message(2, b"Failsafe: offboard loss, land"),
    lambda: M.MAVLink_battery_status_message(0, 0, 1, 32767, [4000] * 4 + [65535] * 6, 1800,
                                             5, -1, 50, 600, 1),
    lambda: M.MAVLink_autopilot_version_message(0xFFFF, 1, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                1, 2, 3),
    lambda: M.MAVLink_param_value_message(b"MPC_XY_VEL_MAX", 12.0, 9, 35, 0),
])
def test_fast_pack_is_byte_identical_to_pymavlink(make):
    sink = FrameSink()
    mav = new_mavlink(sink, 7, 1)
    mav.seq = 200
    mav.send(make())
    assert pack_unsigned(make(), 200, 7, 1) == sink.drain()[0]


def test_param_encodings():
    px4 = ParamStore(PX4_PARAMS, bytewise=True)
    ardu = ParamStore(ARDUCOPTER_PARAMS, bytewise=False)
    wire = px4.wire_value("COM_OBL_RC_ACT")  # int32 0, bytewise
    assert struct.pack("<f", wire) == struct.pack("<i", 0)
    assert px4.set("COM_OBL_RC_ACT", 3)
    assert struct.unpack("<i", struct.pack("<f", px4.wire_value("COM_OBL_RC_ACT")))[0] == 3
    assert px4.from_wire("COM_OBL_RC_ACT", struct.unpack("<f", struct.pack("<i", 5))[0],
                         M.MAV_PARAM_TYPE_INT32) == 5
    assert ardu.wire_value("RTL_ALT") == 1500.0  # C cast
    assert not ardu.set("DISARM_DELAY", 2.5)     # integers must be integral
    assert not ardu.set("WPNAV_SPEED", math.inf)
    assert not px4.set("MPC_XY_VEL_MAX", -1.0)


def test_px4_custom_mode_layout():
    assert px4_custom_mode(6) == 0x00060000            # OFFBOARD
    assert px4_custom_mode(4, 3) == 0x03040000         # AUTO.LOITER


def test_geodetic_round_trip():
    origin = (47.397742, 8.545594, 488.0)
    lat, lon, alt = enu_to_geodetic(origin, 120.0, -80.0, 15.0)
    assert lat < origin[0] and lon > origin[1] and alt == 503.0
    assert geodetic_to_enu(origin, lat, lon, alt) == pytest.approx((120.0, -80.0, 15.0))


def test_legacy_set_mode_message(lockstep):
    v, gcs = lockstep("ardupilot")
    gcs.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)  # GUIDED
    acks = [m for m in gcs.tick() if m.get_type() == "COMMAND_ACK"]
    assert acks[0].command == M.MAVLINK_MSG_ID_SET_MODE and acks[0].result == 0
    assert v.mode.name == "GUIDED"


@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_field_packer_matches_pymavlink_for_every_telemetry_message(lockstep, flavor):
    from emulator.autopilot.mav import field_packer
    v, gcs = lockstep(flavor, battery_initial=0.5)
    gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    gcs.run(0.5)
    sink = FrameSink()
    mav = new_mavlink(sink, 1, 1)
    built = 0
    for mid, build in v.telemetry.builders.items():
        fields = build()
        if fields is None:
            continue
        cls, values = fields
        assert cls.id == mid
        mav.send(cls(*values))
        assert field_packer(cls).frame(values, mav.seq - 1, 1, 1) == sink.drain()[0], cls
        built += 1
    assert built >= 15
