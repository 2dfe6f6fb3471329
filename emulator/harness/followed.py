"""One drone flown by a real autopilot, as the sensors follower sees it: its true pose.

A second MAVLink connection to the autopilot (ArduCopter SITL: TCP 5762+10 i or
5763+10 i, its SERIAL1/2; any URL ``fp_flight.vehicle.open_transport`` takes) asks for
SIM_STATE (#108, the simulator's truth: attitude, ``lat_int``/``lon_int`` in 1e-7 deg, alt
m AMSL; ArduPilot ``libraries/SITL/SITL.cpp`` ``simstate_send``) at ``TRUTH_HZ``; from PX4
HIL_STATE_QUATERNION (#115), which PX4 fills from its simulator's ground-truth topics
(``src/modules/mavlink/streams/HIL_STATE_QUATERNION.hpp``: vehicle_attitude_groundtruth,
vehicle_global_position_groundtruth, vehicle_local_position_groundtruth, published by SIH,
``src/modules/sih/sih.cpp`` ``publish_sih``); and only for autopilots with neither,
LOCAL_POSITION_NED + ATTITUDE (their estimate, in the LOCAL_NED frame about the vehicle's
home = its start). The estimate is not the truth: PX4 SIH's EKF2 height was measured 1-3 m
off its ground truth in a 2 m flight band (the vehicle sat on the ground while its estimate
said 2 m), so a follower on the estimate casts scans and checks collisions where the
vehicle is not. HEARTBEATs give the armed state.

Frames: the mission's world ENU (m), body FLU. A geodetic fix becomes world ENU about
``home`` (the SITL's ``--home``, placed at the drone's start pose; without one, the first
truth sample is taken as the start), with ArduPilot's own flat-earth scaling
(``libraries/AP_Common/Location.cpp``: ``LOCATION_SCALING_FACTOR`` m per 1e-7 deg, the
longitude scaled by the cosine of the mean latitude), so the world positions agree with
the autopilot's LOCAL_POSITION_NED to the millimetre over a mission's extent.

Several autopilots sending to one UDP port (every PX4 SITL instance's GCS link sends to
14550: ``ROMFS/px4fmu_common/init.d-posix/px4-rc.mavlink``, ``mavlink start -u 18570+N``
with no ``-o``, so the default remote 14550; ``init.d-posix/rcS`` sets ``MAV_SYS_ID`` to
N+1) share one socket (:func:`open_followed`, :class:`SharedUdp`): each datagram goes to
the drone whose ``?sysid=`` its first message carries, and each drone answers the address
its datagrams come from (PX4 instance N: 127.0.0.1:18570+N, measured on the real binary).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs, urlparse

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from emulator.lidar_service import Home
from fp_flight.vehicle import Transport, open_transport, parse_url
from fp_flight.vehicle.transport import Address, UdpTransport

LOCATION_SCALING_FACTOR = 0.011131884502145034
"""m per 1e-7 deg of latitude (ArduPilot AP_Common/Location.h)."""
TRUTH_HZ = 50.0
"""SIM_STATE / HIL_STATE_QUATERNION / LOCAL_POSITION_NED / ATTITUDE rate asked for
(autopilot time)."""
EARTH_RADIUS_PX4 = 6371000.0
"""m, PX4's CONSTANTS_RADIUS_OF_EARTH (``src/lib/geo/geo.h``), SIH's flat-earth radius."""
TRUTH_SOURCES = ("SIM_STATE", "HIL_STATE_QUATERNION")
"""Messages that carry a simulator's truth; the first of them heard wins over estimates."""
HISTORY_NS = 2_000_000_000
"""How far back the received poses are kept (ns), for sweeps cast late."""
REQUEST_EVERY_S = 2.0
"""Streams are asked for again while none arrives (the link came up later, a reboot)."""
FORCE_DISARM = 21196.0
"""MAV_CMD_COMPONENT_ARM_DISARM param2 that disarms in flight (ArduPilot AP_Arming.cpp,
PX4 commander: the magic force value)."""
SHARED_BACKLOG = 4096
"""Datagrams kept per system on a shared socket between two polls (older ones dropped)."""
_ENU_FROM_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FRD_FROM_FLU = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class Geo:
    """A geodetic point: latitude, longitude (deg), altitude (m AMSL)."""

    lat: float
    lon: float
    alt: float


def enu_from_geo(origin: Geo, lat: float, lon: float, alt: float) -> np.ndarray:
    """East, north, up (m) of (lat, lon deg, alt m) from ``origin``, as ArduPilot scales."""
    scale = math.cos(math.radians((lat + origin.lat) / 2.0))
    north = (lat - origin.lat) * 1e7 * LOCATION_SCALING_FACTOR
    east = (lon - origin.lon) * 1e7 * LOCATION_SCALING_FACTOR * scale
    return np.array([east, north, alt - origin.alt])


def geo_from_enu(origin: Geo, east: float, north: float, up: float) -> Geo:
    """The point ``(east, north, up)`` m from ``origin`` (inverse of :func:`enu_from_geo`)."""
    lat = origin.lat + north / (1e7 * LOCATION_SCALING_FACTOR)
    scale = math.cos(math.radians((lat + origin.lat) / 2.0))
    return Geo(lat, origin.lon + east / (1e7 * LOCATION_SCALING_FACTOR * scale), origin.alt + up)


def enu_from_geo_px4(origin: Geo, lat: float, lon: float, alt: float) -> np.ndarray:
    """East, north, up (m) of (lat, lon deg, alt m) from ``origin``, inverting PX4 SIH's
    flat earth (``src/modules/sih/sih.cpp`` ``reconstruct_sensors_signals``: lat = LAT0 +
    degrees(x / R), lon = LON0 + degrees(y / R) / cos(LAT0), R = 6371000 m,
    CONSTANTS_RADIUS_OF_EARTH)."""
    north = math.radians(lat - origin.lat) * EARTH_RADIUS_PX4
    east = math.radians(lon - origin.lon) * EARTH_RADIUS_PX4 * math.cos(math.radians(origin.lat))
    return np.array([east, north, alt - origin.alt])


def rotation_enu_from_quaternion(q: Sequence[float]) -> np.ndarray:
    """World ENU from body FLU (3x3) for a MAVLink attitude quaternion (w, x, y, z; NED
    from FRD, as HIL_STATE_QUATERNION carries it); normalised first."""
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    ned_from_frd = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return _ENU_FROM_NED @ ned_from_frd @ _FRD_FROM_FLU


def rotation_enu(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """World ENU from body FLU (3x3) for an attitude given as NED/FRD Euler angles (rad,
    yaw from north, clockwise), as MAVLink's ATTITUDE and SIM_STATE carry it."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    ned_from_frd = np.array([
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp]])
    return _ENU_FROM_NED @ ned_from_frd @ _FRD_FROM_FLU


def datagram_sysid(data: bytes) -> int | None:
    """The system id of a datagram's first MAVLink message (v2: STX 0xFD, sysid at byte 5;
    v1: STX 0xFE, byte 3); None if it does not start with one."""
    if len(data) >= 6 and data[0] == 0xFD:
        return data[5]
    if len(data) >= 4 and data[0] == 0xFE:
        return data[3]
    return None


class SharedUdp:
    """One ``udpin`` socket several autopilots send to, split by MAVLink system id: a
    :class:`SharedPort` per system. Closed with its last port."""

    def __init__(self, url: str) -> None:
        self.transport = open_transport(url)
        assert isinstance(self.transport, UdpTransport)
        self.inbox: dict[int, deque[tuple[bytes, Address]]] = {}
        self.dropped = 0
        """Datagrams of no system a port was opened for."""
        self._open = 0

    def port(self, sysid: int) -> SharedPort:
        if sysid in self.inbox:
            raise ValueError(f"system {sysid} followed twice on {self.transport.url}")
        self.inbox[sysid] = deque(maxlen=SHARED_BACKLOG)
        self._open += 1
        return SharedPort(self, sysid)

    def pump(self) -> None:
        """Move every pending datagram into its system's inbox."""
        while got := self.transport.recv_datagrams():
            for data, addr in got:
                box = self.inbox.get(datagram_sysid(data))  # type: ignore[arg-type]
                if box is None:
                    self.dropped += 1
                else:
                    box.append((data, addr))

    def release(self) -> None:
        self._open -= 1
        if self._open == 0:
            self.transport.close()


class SharedPort:
    """System ``sysid``'s view of a :class:`SharedUdp`: its datagrams in, replies out to the
    address it adopts (as :class:`~fp_flight.vehicle.transport.UdpTransport`)."""

    def __init__(self, hub: SharedUdp, sysid: int) -> None:
        self.hub, self.sysid = hub, sysid
        self.url = f"{hub.transport.url}?sysid={sysid}"
        self.peer: Address | None = None
        self.closed = False

    def recv_datagrams(self) -> list[tuple[bytes, Address]]:
        self.hub.pump()
        box = self.hub.inbox[self.sysid]
        got = list(box)
        box.clear()
        return got

    def adopt(self, addr: Address) -> None:
        self.peer = addr

    def send(self, data: bytes) -> None:
        if self.peer is not None and not self.closed:
            try:
                self.hub.transport.sock.sendto(data, self.peer)
            except OSError:
                self.hub.transport.stats.send_errors += 1

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.hub.release()


def _sysid(url: str) -> int | None:
    q = parse_qs(urlparse(url).query)
    return int(q["sysid"][0]) if "sysid" in q else None


def open_followed(urls: Sequence[str]) -> list[Transport | SharedPort]:
    """A connection per URL; ``udpin`` URLs naming the same port, each with a ``?sysid=``,
    share one socket (:class:`SharedUdp`). BadInput for a URL that cannot be opened."""
    keys = []
    for u in urls:
        ep = parse_url(u.split("?")[0])
        keys.append((ep.host, ep.port) if ep.kind == "udpin" and _sysid(u) is not None
                    else None)
    hubs: dict[tuple[str, int], SharedUdp] = {}
    out: list[Transport | SharedPort] = []
    try:
        for u, key in zip(urls, keys, strict=True):
            if key is None or keys.count(key) < 2:
                out.append(open_transport(u.split("?")[0]))
                continue
            if key not in hubs:
                hubs[key] = SharedUdp(u.split("?")[0])
            sysid = _sysid(u)
            assert sysid is not None
            out.append(hubs[key].port(sysid))
    except BaseException:
        for t in out:
            t.close()
        raise
    return out


@dataclass
class TruthView:
    """What the truth log reads of a vehicle (``emulator.harness.summary.log_truth``):
    world ENU position (m) and yaw (deg, ENU)."""

    position_enu: np.ndarray
    yaw_deg: float


class FollowedDrone:
    """Drone ``drone``'s autopilot at ``url`` (``?sysid=N`` picks one system on a shared
    port); ``start``: its start pose in the world; ``home``: the geodetic point of that
    start (None: its first truth sample). Call :meth:`poll` often; ``pose`` is the latest
    world-from-body 4x4 (None before the first sample). ``transport``: the connection
    already open for ``url`` (:func:`open_followed`; None: open it)."""

    def __init__(self, drone: int, url: str, start: Home, home: Geo | None = None,
                 transport: Transport | SharedPort | None = None) -> None:
        self.drone = drone
        self.sysid = _sysid(url)
        self.url = url.split("?")[0]
        self.start = start
        self.home = home
        self.transport: Transport | SharedPort = (
            open_transport(self.url) if transport is None else transport)
        self.parser = mav.MAVLink(None, srcSystem=250, srcComponent=mav.MAV_COMP_ID_PERIPHERAL)
        self.parser.robust_parsing = True
        self.pose: np.ndarray | None = None
        self.pose_ns: int | None = None
        self.velocity = np.zeros(3)
        self.armed = False
        self.heartbeat_ns: int | None = None
        self.source = ""
        """``SIM_STATE`` or ``HIL_STATE_QUATERNION`` (truth) or ``LOCAL_POSITION_NED`` (the
        autopilot's estimate)."""
        self.target: tuple[int, int] | None = None
        self.messages = 0
        self.history: deque[tuple[int, np.ndarray]] = deque()
        """(receive time ns, world-from-body 4x4) of the last ``HISTORY_NS``."""
        self._requested_ns: int | None = None
        self._attitude: tuple[float, float, float] | None = None
        self._truth_id = mav.MAVLINK_MSG_ID_SIM_STATE
        """The truth message asked for: HIL_STATE_QUATERNION from PX4, else SIM_STATE."""

    @property
    def truth(self) -> TruthView:
        p = self.pose[:3, 3].copy() if self.pose is not None else np.array(
            [self.start.x, self.start.y, self.start.z])
        return TruthView(position_enu=p, yaw_deg=self.yaw_deg())

    def yaw_deg(self) -> float:
        """ENU yaw (deg, 0 = east, CCW) of the latest pose (the start yaw before one)."""
        if self.pose is None:
            return float(self.start.yaw_deg)
        return math.degrees(math.atan2(self.pose[1, 0], self.pose[0, 0]))

    def poll(self, now_ns: int) -> None:
        """Read everything pending; ask for the streams while they do not come. Over UDP
        (PX4's GCS link) we answer the sender whose datagrams carry our autopilot's
        messages."""
        t = self.transport
        if isinstance(t, UdpTransport | SharedPort):
            for data, addr in t.recv_datagrams():
                before = self.messages
                for msg in self.parser.parse_buffer(data) or ():
                    self._handle(msg, now_ns)
                if self.messages > before:
                    t.adopt(addr)
        else:
            data = t.recv()
            if data:
                for msg in self.parser.parse_buffer(data) or ():
                    self._handle(msg, now_ns)
        # asked again while no pose comes, and while only the estimate comes: PX4 streams
        # LOCAL_POSITION_NED on its GCS link unasked, its truth only when asked
        quiet = self.pose_ns is None or now_ns - self.pose_ns > REQUEST_EVERY_S * 1e9 or (
            self.source not in TRUTH_SOURCES)
        if self.target is not None and quiet and (
                self._requested_ns is None or now_ns - self._requested_ns > REQUEST_EVERY_S * 1e9):
            self._requested_ns = now_ns
            # each stack's truth stream only (ArduPilot answers a request for #115 with a
            # "No ap_message" STATUSTEXT the agent's log would show)
            for msg_id in (self._truth_id, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                           mav.MAVLINK_MSG_ID_ATTITUDE):
                self._command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / TRUTH_HZ)

    def force_disarm(self) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM(0, 21196): disarm even in flight (a crash)."""
        self._command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_DISARM)

    def close(self) -> None:
        self.transport.close()

    def _command(self, command: int, *params: float) -> None:
        if self.target is None:
            return
        p = (tuple(float(x) for x in params) + (0.0,) * 7)[:7]
        msg = self.parser.command_long_encode(self.target[0], self.target[1], command, 0, *p)
        self.transport.send(bytes(msg.pack(self.parser)))
        self.parser.seq = (self.parser.seq + 1) % 256

    def _handle(self, msg: Any, now_ns: int) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype == "HEARTBEAT" and self.target is None and msg.type not in (
                mav.MAV_TYPE_GCS, mav.MAV_TYPE_ONBOARD_CONTROLLER) and msg.autopilot != \
                mav.MAV_AUTOPILOT_INVALID and (self.sysid is None or src[0] == self.sysid):
            self.target = src
            self._truth_id = (mav.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
                              if msg.autopilot == mav.MAV_AUTOPILOT_PX4
                              else mav.MAVLINK_MSG_ID_SIM_STATE)
        if src != self.target:
            return
        self.messages += 1
        if mtype == "HEARTBEAT":
            self.heartbeat_ns = now_ns
            self.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        elif mtype == "SIM_STATE":
            self._on_sim_state(msg, now_ns)
        elif mtype == "HIL_STATE_QUATERNION" and self.source != "SIM_STATE":
            self._on_hil_state(msg, now_ns)
        elif mtype == "ATTITUDE":
            self._attitude = (msg.roll, msg.pitch, msg.yaw)
        elif mtype == "LOCAL_POSITION_NED" and self.source not in TRUTH_SOURCES:
            self._on_local_position(msg, now_ns)

    def _on_sim_state(self, msg: Any, now_ns: int) -> None:
        lat = msg.lat_int * 1e-7 if msg.lat_int else msg.lat * 1e-7
        lon = msg.lon_int * 1e-7 if msg.lon_int else msg.lon * 1e-7
        vals = (lat, lon, msg.alt, msg.roll, msg.pitch, msg.yaw)
        if not all(math.isfinite(v) for v in vals):
            return
        if self.home is None:
            self.home = Geo(lat, lon, msg.alt)
        enu = enu_from_geo(self.home, lat, lon, msg.alt)
        self.source = "SIM_STATE"
        self._set(now_ns, enu, rotation_enu(msg.roll, msg.pitch, msg.yaw),
                  _ENU_FROM_NED @ np.array([msg.vn, msg.ve, msg.vd]))

    def _on_hil_state(self, msg: Any, now_ns: int) -> None:
        """PX4's ground truth: lat/lon 1e-7 deg, alt mm AMSL, velocity cm/s NED."""
        lat, lon, alt = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
        q = tuple(msg.attitude_quaternion)
        if not all(math.isfinite(v) for v in (lat, lon, alt, *q)) or not any(q) or (
                msg.lat == 0 and msg.lon == 0):
            return  # an empty stream (no simulator publishes ground truth) sends zeros
        if self.home is None:
            self.home = Geo(lat, lon, alt)
        self.source = "HIL_STATE_QUATERNION"
        self._set(now_ns, enu_from_geo_px4(self.home, lat, lon, alt),
                  rotation_enu_from_quaternion(q),
                  _ENU_FROM_NED @ (np.array([msg.vx, msg.vy, msg.vz], dtype=float) * 0.01))

    def _on_local_position(self, msg: Any, now_ns: int) -> None:
        if self._attitude is None:
            return
        ned = np.array([msg.x, msg.y, msg.z])
        vel = np.array([msg.vx, msg.vy, msg.vz])
        if not (np.all(np.isfinite(ned)) and np.all(np.isfinite(vel))):
            return
        self.source = "LOCAL_POSITION_NED"
        self._set(now_ns, _ENU_FROM_NED @ ned, rotation_enu(*self._attitude), _ENU_FROM_NED @ vel)

    def _set(self, now_ns: int, offset_enu: np.ndarray, rot: np.ndarray, vel: np.ndarray) -> None:
        pose = np.eye(4)
        pose[:3, :3] = rot
        pose[:3, 3] = np.array([self.start.x, self.start.y, self.start.z]) + offset_enu
        self.pose, self.pose_ns, self.velocity = pose, now_ns, vel
        self.history.append((now_ns, pose))
        while len(self.history) > 2 and now_ns - self.history[0][0] > HISTORY_NS:
            self.history.popleft()

    def pose_at(self, t_ns: int) -> np.ndarray | None:
        """The world-from-body pose received nearest to ``t_ns`` (our clock; samples
        every 1 / TRUTH_HZ s, the last ``HISTORY_NS`` kept); None before the first."""
        if not self.history:
            return None
        return min(self.history, key=lambda s: abs(s[0] - t_ns))[1]


__all__ = ["FORCE_DISARM", "FollowedDrone", "Geo", "SharedPort", "SharedUdp", "TruthView",
           "datagram_sysid", "enu_from_geo", "enu_from_geo_px4", "geo_from_enu", "open_followed",
           "rotation_enu", "rotation_enu_from_quaternion"]
