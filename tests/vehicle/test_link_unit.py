"""VehicleLink on its own: real MAVLink bytes from a scripted peer over a pipe."""

import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav

from fp_flight.clock import ManualClock
from fp_flight.control.limiter import Geofence, SetpointLimiter
from fp_flight.control.setpoint import Setpoint
from fp_flight.mission import LimitsConfig
from fp_flight.vehicle import LinkConfig, Phase, PipeTransport, VehicleLink

HOME = (10.0, 20.0, 0.5)


class Peer:
    """Encodes messages as an autopilot (or any other system) would."""

    def __init__(self, sysid=1, compid=1):
        self.out = bytearray()
        self.mav = mav.MAVLink(self, srcSystem=sysid, srcComponent=compid)

    def write(self, b):
        self.out += b

    def take(self):
        b, self.out = bytes(self.out), bytearray()
        return b


def px4_heartbeat(peer, main=4, sub=3, armed=False):
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    peer.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base,
                            (main << 16) | (sub << 24), mav.MAV_STATE_STANDBY)


def make(**kw):
    clock = ManualClock()
    ours, theirs = PipeTransport.pair()
    link = VehicleLink(ours, clock, LinkConfig(start_enu=HOME, **kw))
    return link, theirs, clock


def decode(data):
    p = mav.MAVLink(None)
    p.robust_parsing = True
    return [m for m in (p.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]


def test_own_heartbeat_is_an_onboard_computer():
    link, pipe, clock = make()
    link.update()
    hb = [m for m in decode(pipe.recv()) if m.get_type() == "HEARTBEAT"]
    assert hb and hb[0].type == mav.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb[0].autopilot == mav.MAV_AUTOPILOT_INVALID
    assert hb[0].get_srcComponent() == mav.MAV_COMP_ID_ONBOARD_COMPUTER
    clock.advance(500_000_000)
    link.update()
    assert not [m for m in decode(pipe.recv()) if m.get_type() == "HEARTBEAT"]  # 1 Hz
    clock.advance(500_000_000)
    link.update()
    assert [m for m in decode(pipe.recv()) if m.get_type() == "HEARTBEAT"]


def test_detects_px4_and_ignores_gcs_heartbeats():
    link, pipe, clock = make()
    gcs = Peer(sysid=255, compid=190)
    gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    pipe.send(gcs.take())
    link.update()
    assert link.phase == Phase.CONNECTING and link.stats.foreign_messages == 1
    ap = Peer(sysid=7)
    px4_heartbeat(ap, main=3, sub=0)
    pipe.send(ap.take())
    link.update()
    assert link.phase == Phase.PREFLIGHT
    assert link.state.flavor == "px4" and link.state.system_id == 7
    assert link.state.mode == "POSCTL" and link.state.connected
    assert link.mav.srcSystem == 7  # a companion shares its autopilot's system id


def test_telemetry_converted_to_world_enu():
    link, pipe, clock = make()
    ap = Peer()
    px4_heartbeat(ap)
    ap.mav.local_position_ned_send(0, 4.0, 3.0, -2.0, 0.5, -1.0, -0.25)  # N, E, D
    ap.mav.attitude_send(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # facing north
    pipe.send(ap.take())
    link.update()
    assert np.allclose(link.state.position, [13.0, 24.0, 2.5])
    assert np.allclose(link.state.velocity, [-1.0, 0.5, 0.25])
    assert link.state.yaw_deg == pytest.approx(90.0)


def test_malformed_bytes_are_counted_never_raised():
    link, pipe, clock = make()
    rng = np.random.default_rng(1)
    ap = Peer()
    px4_heartbeat(ap)
    good = ap.take()
    broken = bytearray(good)
    broken[-1] ^= 0xFF  # bad CRC
    pipe.send(rng.integers(0, 256, 4000, dtype=np.uint8).tobytes())
    pipe.send(bytes(broken))
    pipe.send(good[:5])  # truncated, then the rest later
    link.update()
    assert link.stats.bad_messages >= 1
    pipe.send(good[5:] + os.urandom(64) + good)
    link.update()
    assert link.state.flavor == "px4"  # the good frames still got through


def test_setpoints_need_the_limiter_and_go_out_in_ned():
    link, pipe, clock = make()
    with pytest.raises(TypeError):
        link.send_setpoint(Setpoint(0, [0, 0, 0], [0, 0, 0], 0.0))
    lim = SetpointLimiter(LimitsConfig(), Geofence(np.zeros(3) - 50, np.zeros(3) + 50))
    lim.reset(np.array([11.0, 22.0, 2.0]), 0.0, 0)
    sp = lim.apply(Setpoint(50_000_000, [11.0, 22.0, 2.0], [0.05, 0.0, 0.0], 0.0))
    assert not link.send_setpoint(sp)  # not flying yet: ignored, counted
    assert link.stats.setpoints_ignored == 1
    link._set_phase(Phase.READY)  # as if the takeoff had happened
    link.state.system_id = 1
    assert link.send_setpoint(sp)
    msgs = [m for m in decode(pipe.recv()) if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    m = msgs[-1]
    assert (m.x, m.y, m.z) == pytest.approx((2.0, 1.0, -1.5))
    assert (m.vx, m.vy, m.vz) == pytest.approx((0.0, 0.05, 0.0))
    assert m.yaw == pytest.approx(np.pi / 2)  # ENU east = NED 90 deg
    assert m.coordinate_frame == mav.MAV_FRAME_LOCAL_NED
    assert m.type_mask & mav.POSITION_TARGET_TYPEMASK_X_IGNORE == 0
    assert m.type_mask & mav.POSITION_TARGET_TYPEMASK_AX_IGNORE


def test_heartbeat_timeout_is_link_lost_and_back():
    link, pipe, clock = make(heartbeat_timeout_s=2.0)
    ap = Peer()
    px4_heartbeat(ap)
    pipe.send(ap.take())
    link.update()
    assert link.phase == Phase.PREFLIGHT
    clock.advance(2_500_000_000)
    link.update()
    assert link.phase == Phase.LINK_LOST and not link.state.connected
    assert link.stats.link_losses == 1
    px4_heartbeat(ap)
    pipe.send(ap.take())
    link.update()
    assert link.phase == Phase.PREFLIGHT and link.state.connected


def test_nonfinite_telemetry_is_dropped_and_counted():
    link, pipe, clock = make()
    ap = Peer()
    px4_heartbeat(ap)
    ap.mav.local_position_ned_send(0, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0)
    ap.mav.local_position_ned_send(0, float("nan"), 2.0, -3.0, 0.0, float("inf"), 0.0)
    ap.mav.attitude_send(0, 0.0, 0.0, float("nan"), 0.0, 0.0, 0.0)
    pipe.send(ap.take())
    link.update()
    assert np.allclose(link.state.position, [12.0, 21.0, 3.5])
    assert np.isfinite(link.state.yaw_deg)
    assert link.stats.bad_messages == 2


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["lpos", "att", "ack", "hb", "text", "junk"]),
                          st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32),
                                   min_size=7, max_size=7),
                          st.integers(0, 2**32 - 1)), max_size=30))
def test_fuzzed_messages_never_raise(items):
    link, pipe, clock = make()
    link.start()
    ap = Peer()
    for kind, f, n in items:
        if kind == "lpos":
            ap.mav.local_position_ned_send(n, *f[:6])
        elif kind == "att":
            ap.mav.attitude_send(n, *f[:6])
        elif kind == "ack":
            ap.mav.command_ack_send(n % 65536, n % 256)
        elif kind == "hb":
            ap.mav.heartbeat_send(n % 40, n % 20, n % 256, n, n % 9)
        elif kind == "text":
            ap.mav.statustext_send(n % 8, b"x" * (n % 50))
        else:
            ap.out += n.to_bytes(4, "little") * 3
        pipe.send(ap.take())
        clock.advance(100_000_000)
        link.update()
    assert np.all(np.isfinite(link.state.position)) and np.isfinite(link.state.yaw_deg)
