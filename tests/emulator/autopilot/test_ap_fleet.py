"""Several vehicles in one server: distinct system ids on distinct ports, each answering
only its own client (PX4 over UDP, ArduPilot over TCP, 2 and 10 vehicles)."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from ap_helpers import free_tcp_ports, free_udp_ports

from emulator.autopilot.mav import FrameSink, mavlink, new_mavlink
from emulator.autopilot.server import ServeOptions, Server

M = mavlink


def _start(opts: ServeOptions):
    srv = Server(opts)
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    return srv, th


def _request_version(sysid: int) -> bytes:
    sink = FrameSink()
    mav = new_mavlink(sink, 255, 190)
    mav.command_long_send(sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                          M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    return b"".join(sink.drain())


def _collect(recv, parser, want, timeout: float = 10.0) -> set:
    """Parse what ``recv()`` returns until ``want(msgs)`` holds."""
    msgs: list = []
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        try:
            data = recv()
        except (BlockingIOError, TimeoutError):
            continue
        msgs += [m for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
        if want(msgs):
            return msgs
    raise AssertionError("timed out")


@pytest.mark.parametrize("n", [2, 10])
def test_px4_fleet_over_udp(n):
    base = free_udp_ports(n)
    socks = []
    for i in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", base + i))
        s.settimeout(0.2)
        socks.append(s)
    srv, th = _start(ServeOptions(vehicles=n, flavor="px4", base_port=base, quiet=True))
    try:
        for i, s in enumerate(socks):
            parser = new_mavlink(None, 255, 190)
            addr = {}

            def recv(s=s, addr=addr):
                data, a = s.recvfrom(65535)
                addr["a"] = a
                return data

            msgs = _collect(recv, parser, lambda ms: any(m.get_type() == "HEARTBEAT" for m in ms))
            assert {m.get_srcSystem() for m in msgs} == {i + 1}
            # reply to the sender: only this vehicle answers, with its own version
            s.sendto(_request_version(i + 1), addr["a"])
            msgs = _collect(recv, parser, lambda ms: any(
                m.get_type() == "AUTOPILOT_VERSION" for m in ms))
            acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
            assert acks and acks[0].result == M.MAV_RESULT_ACCEPTED
            assert {m.get_srcSystem() for m in msgs} == {i + 1}
        assert all(v.counters.wrong_target == 0 for v in srv.fleet.vehicles)
        # a command for vehicle 2 sent to vehicle 1's socket is dropped as wrong target
        socks[0].sendto(_request_version(2), srv.links[0].sock.getsockname())
        c = srv.fleet.vehicles[0].counters
        t_end = time.monotonic() + 5
        while c.wrong_target == 0 and time.monotonic() < t_end:
            time.sleep(0.02)
        assert c.wrong_target == 1
    finally:
        srv.stop()
        th.join(5)
        srv.close()
        for s in socks:
            s.close()


@pytest.mark.parametrize("n", [2, 10])
def test_ardupilot_fleet_over_tcp(n):
    base = free_tcp_ports(n)
    srv, th = _start(ServeOptions(vehicles=n, flavor="ardupilot", base_port=base, quiet=True))
    clients = []
    try:
        for i in range(n):
            c = socket.create_connection(("127.0.0.1", base + 10 * i), timeout=5)
            c.settimeout(0.2)
            clients.append(c)
            parser = new_mavlink(None, 255, 190)
            kind = "HEARTBEAT" if i == 0 else "ATTITUDE"  # 1 Hz vs 4 Hz: keep the test short
            msgs = _collect(lambda c=c: c.recv(65536), parser,
                            lambda ms, k=kind: any(m.get_type() == k for m in ms))
            assert {m.get_srcSystem() for m in msgs} == {i + 1}
            if i == 0:
                hb = next(m for m in msgs if m.get_type() == "HEARTBEAT")
                assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
        # a second client on vehicle 1 is served too, and its commands are answered to all
        extra = socket.create_connection(("127.0.0.1", base), timeout=5)
        extra.settimeout(0.2)
        clients.append(extra)
        extra.sendall(_request_version(1))
        msgs = _collect(lambda: extra.recv(65536), new_mavlink(None, 255, 190),
                        lambda ms: any(m.get_type() == "AUTOPILOT_VERSION" for m in ms))
        assert {m.get_srcSystem() for m in msgs} == {1}
    finally:
        for c in clients:
            c.close()
        srv.stop()
        th.join(5)
        srv.close()
