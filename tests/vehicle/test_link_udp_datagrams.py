"""Issue 16 item 2, agent side: over ``udpin`` the link parses each datagram on its own (a
stray or truncated datagram does not cost it the autopilot's next frames) and sends only to
the sender of the autopilot it follows (garbage or another system's datagrams from other
ports do not redirect its setpoints). Real UDP sockets on 127.0.0.1 against an emulated PX4
served in a thread."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from emulator.autopilot.server import ServeOptions, Server
from emulator.clock import ScaledWallClock
from fp_flight.control.limiter import Geofence, SetpointLimiter
from fp_flight.control.setpoint import Setpoint
from fp_flight.mission import LimitsConfig
from fp_flight.vehicle import LinkConfig, Phase, VehicleLink, open_transport

SPEEDUP = 3.0
STRAY = b"\xfd\xff\x00"  # the start of a MAVLink 2 frame announcing a 255-byte payload


class _Out:
    """Where pymavlink writes frames: kept to be sent as one datagram."""

    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        self.data += bytes(data)


def _heartbeat(system: int) -> bytes:
    out = _Out()
    m = mav.MAVLink(out, srcSystem=system, srcComponent=1)
    m.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, mav.MAV_STATE_STANDBY)
    return out.data


def _sock() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def _pending(s: socket.socket) -> int:
    """Bytes waiting on a non-blocking socket (drained)."""
    n = 0
    while True:
        try:
            n += len(s.recv(65536))
        except BlockingIOError:
            return n


@contextmanager
def _served_px4(port: int) -> Iterator[Server]:
    srv = Server(ServeOptions(vehicles=1, flavor="px4", base_port=port, speedup=SPEEDUP,
                              quiet=True))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    try:
        yield srv
    finally:
        srv.stop()
        th.join(5)
        srv.close()


def _run(link: VehicleLink, until: Callable[[], bool], wall_s: float,
         each: Callable[[], None] = lambda: None) -> bool:
    """Update the link (``each`` just before every update) until ``until()``."""
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        each()
        link.update()
        if until():
            return True
        time.sleep(0.002)
    return False


def test_a_truncated_frame_does_not_swallow_the_next_datagram():
    """Transport+parser level: a 3-byte datagram from one port, then the autopilot's
    heartbeat in its own datagram from another: the heartbeat is heard at once."""
    t = open_transport("udpin://127.0.0.1:0")
    stranger, autopilot = _sock(), _sock()
    link = VehicleLink(t, ScaledWallClock(1.0), LinkConfig())
    try:
        stranger.sendto(STRAY, ("127.0.0.1", t.local_port))
        autopilot.sendto(_heartbeat(1), ("127.0.0.1", t.local_port))
        assert _run(link, lambda: t.stats.bytes_in >= len(STRAY) + 21, 5.0)
        assert link.state.system_id == 1 and link.phase == Phase.PREFLIGHT
        assert link.stats.rx_messages == 1 and link.stats.bad_messages == 1  # the stray
        link.update()  # our heartbeat goes to the autopilot, not to the stranger
        time.sleep(0.05)
        assert _pending(autopilot) > 0 and _pending(stranger) == 0
    finally:
        for s in (stranger, autopilot):
            s.close()
        t.close()


@pytest.mark.timeout(60)
def test_stray_datagrams_before_each_update_neither_deafen_nor_redirect_the_link():
    """Against a served PX4: before every link update another port sends a stray 3-byte
    datagram, random junk and (once we follow system 1) a valid heartbeat of system 42.
    The link still takes off into READY and holds there in OFFBOARD, with no lost heartbeat
    and no offboard loss; the stranger gets not one byte of ours."""
    clock = ScaledWallClock(SPEEDUP)
    t = open_transport("udpin://127.0.0.1:0", clock)
    stranger = _sock()
    rng = np.random.default_rng(16)
    link = VehicleLink(t, clock, LinkConfig(start_enu=(0.0, 0.0, 0.0)))
    to_us = ("127.0.0.1", t.local_port)

    def strays() -> None:
        stranger.sendto(STRAY, to_us)
        stranger.sendto(rng.integers(0, 256, int(rng.integers(1, 300)), np.uint8).tobytes(),
                        to_us)
        if link.state.system_id is not None:
            stranger.sendto(_heartbeat(42), to_us)

    lim = SetpointLimiter(LimitsConfig(), Geofence(np.full(3, -20.0), np.full(3, 20.0)))
    hold: list[np.ndarray] = []  # where READY began (world ENU, m)
    last_sp = [0]

    def fly() -> None:
        """Strays, then (in READY) a 20 Hz hold setpoint where READY began."""
        strays()
        if link.phase != Phase.READY:
            return
        now = clock.now_ns()
        if not hold:
            lim.reset(link.state.position, link.state.yaw_deg, now)
            hold.append(link.state.position.copy())
        if now - last_sp[0] >= 50_000_000:
            last_sp[0] = now
            link.send_setpoint(lim.apply(Setpoint(t_ns=now, position=hold[0],
                                                  velocity=np.zeros(3),
                                                  yaw_deg=link.state.yaw_deg)))

    try:
        with _served_px4(t.local_port) as srv:
            assert _run(link, lambda: link.phase == Phase.PREFLIGHT, 10.0, strays)
            link.start()
            assert _run(link, lambda: link.phase == Phase.READY, 30.0, fly), (
                link.phase, list(link.events))
            t_hold = time.monotonic()
            _run(link, lambda: link.phase != Phase.READY, 3.0, fly)
            assert time.monotonic() - t_hold >= 2.9, (link.phase, list(link.events))
            assert link.phase == Phase.READY and link.state.mode == "OFFBOARD"
            assert link.stats.link_losses == 0 and link.stats.foreign_messages > 0
            assert link.stats.bad_messages > 0  # the strays were seen, and counted
            v = srv.fleet.vehicles[0]
            assert v.counters.offboard_losses == 0 and v.counters.dropped == 0
        assert _pending(stranger) == 0
    finally:
        stranger.close()
        t.close()

