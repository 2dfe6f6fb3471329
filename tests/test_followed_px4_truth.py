"""The sensors follower against a PX4-like autopilot over real UDP and real MAVLink bytes.

PX4 streams LOCAL_POSITION_NED (its EKF2 estimate) on its GCS link unasked, and its
simulator's ground truth as HIL_STATE_QUATERNION only when asked
(``src/modules/mavlink/streams/HIL_STATE_QUATERNION.hpp``). On PX4 SIH the estimate was
measured 0.4-1.6 m off the truth in height near the ground; a follower that took the
estimate cast its scans and checked its collisions where the vehicle was not. Here the
scripted autopilot sends an estimate 1 m too high: the follower must ask for the truth although
poses already come, switch to it, and place the drone where the truth says."""

from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from emulator.harness.followed import (
    EARTH_RADIUS_PX4,
    FollowedDrone,
    Geo,
    enu_from_geo_px4,
    rotation_enu,
    rotation_enu_from_quaternion,
)
from emulator.lidar_service import Home
from emulator.ports import free_port_base

LAT0, LON0, H0 = 47.397742, 8.545594, 489.4  # SIH_LOC_LAT0 / LON0 / H0 defaults


class FakePx4:
    """UDP autopilot (system 1, MAV_AUTOPILOT_PX4): HEARTBEAT, ATTITUDE and an estimate
    LOCAL_POSITION_NED 1 m above the truth at 50 Hz; HIL_STATE_QUATERNION (truth at
    north ``north`` m, ``up`` m, heading east) only once asked by SET_MESSAGE_INTERVAL."""

    def __init__(self, port: int, north: float, up: float) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", port)
        self.north, self.up = north, up
        self.asked: set[int] = set()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        out = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        parser = mav.MAVLink(None)
        yaw = math.pi / 2  # heading east (NED yaw from north)
        q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        while not self._stop.is_set():
            lat = LAT0 + math.degrees(self.north / EARTH_RADIUS_PX4)  # sih.cpp's flat earth
            msgs = [out.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4,
                                         mav.MAV_MODE_FLAG_SAFETY_ARMED, 0, 4),
                    out.attitude_encode(0, 0.0, 0.0, yaw, 0.0, 0.0, 0.0),
                    out.local_position_ned_encode(0, self.north, 0.0, -(self.up + 1.0),
                                                  0.0, 0.0, 0.0)]
            if mav.MAVLINK_MSG_ID_HIL_STATE_QUATERNION in self.asked:
                msgs.append(out.hil_state_quaternion_encode(
                    0, q, 0.0, 0.0, 0.0, int(round(lat * 1e7)), int(round(LON0 * 1e7)),
                    int(round((H0 + self.up) * 1000)), 100, 0, 0, 0, 0, 0, 0, 0))
            for m in msgs:
                self.sock.sendto(m.pack(out), self.dest)
            try:
                data = self.sock.recv(4096)
            except BlockingIOError:
                data = b""
            for m in parser.parse_buffer(data) or ():
                if m.get_type() == "COMMAND_LONG" and m.command == \
                        mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                    self.asked.add(int(m.param1))
            time.sleep(0.02)

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2)
        self.sock.close()


def test_quaternion_and_px4_flat_earth() -> None:
    for roll, pitch, yaw in ((0.1, -0.2, 1.3), (0.0, 0.0, -2.5), (-0.3, 0.25, 0.0)):
        cr, sr = math.cos(roll / 2), math.sin(roll / 2)
        cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
             cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
        assert rotation_enu_from_quaternion(q) == pytest.approx(
            rotation_enu(roll, pitch, yaw), abs=1e-9)
    origin = Geo(LAT0, LON0, H0)
    lat = LAT0 + math.degrees(12.0 / EARTH_RADIUS_PX4)  # sih.cpp: x north 12 m
    lon = LON0 + math.degrees(-5.0 / EARTH_RADIUS_PX4) / math.cos(math.radians(LAT0))
    assert enu_from_geo_px4(origin, lat, lon, H0 + 2.0) == pytest.approx(
        [-5.0, 12.0, 2.0], abs=1e-6)


def test_follower_asks_for_px4_truth_and_flies_on_it() -> None:
    port = free_port_base(1)
    start = Home(x=3.0, y=4.0, z=0.0, yaw_deg=0.0)
    drone = FollowedDrone(0, f"udpin://127.0.0.1:{port}", start)
    fake = FakePx4(port, north=0.0, up=0.0)
    try:
        end = time.monotonic() + 5.0
        while time.monotonic() < end and drone.source != "LOCAL_POSITION_NED":
            drone.poll(time.monotonic_ns())
            time.sleep(0.01)
        assert drone.source == "LOCAL_POSITION_NED"  # the estimate arrives unasked first
        end = time.monotonic() + 10.0
        while time.monotonic() < end and drone.source != "HIL_STATE_QUATERNION":
            drone.poll(time.monotonic_ns())
            time.sleep(0.01)
        assert mav.MAVLINK_MSG_ID_HIL_STATE_QUATERNION in fake.asked
        assert drone.source == "HIL_STATE_QUATERNION"
        fake.north, fake.up = 6.0, 1.5  # the truth moves; the estimate stays 1 m above it
        for _ in range(40):  # later estimates must not override the truth
            drone.poll(time.monotonic_ns())
            time.sleep(0.01)
        assert drone.source == "HIL_STATE_QUATERNION"
        assert drone.pose is not None
        # the first truth sample is the start (home): 6 m north and 1.5 m up of it now,
        # where the truth is, not 2.5 m up where the estimate says
        assert drone.pose[:3, 3] == pytest.approx([3.0, 10.0, 1.5], abs=0.01)
        assert drone.pose[:3, :3] @ np.array([1.0, 0, 0]) == pytest.approx([1.0, 0, 0],
                                                                             abs=1e-6)
        assert drone.velocity == pytest.approx([0.0, 1.0, 0.0], abs=1e-6)  # 100 cm/s north
    finally:
        fake.close()
        drone.close()
