"""Issue 16 item 2: a served PX4 parses every UDP datagram on its own, so no datagram (a
stray 3-byte one, a truncated frame, a fuzz burst from several ports) deafens it to the
next sender's commands; what it drops is counted. ArduPilot's TCP links stay byte streams,
one parser per connection."""

from __future__ import annotations

import random
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from ap_helpers import free_tcp_ports, free_udp_ports, signing_timestamp

from emulator.autopilot import Vehicle
from emulator.autopilot.mav import FrameSink, mavlink, new_mavlink, signing_secret
from emulator.autopilot.server import ServeOptions, Server

M = mavlink


def _request(param2: float = 0.0, command: int = M.MAV_CMD_REQUEST_MESSAGE) -> bytes:
    """One COMMAND_LONG frame: by default MAV_CMD_REQUEST_MESSAGE(AUTOPILOT_VERSION)."""
    sink = FrameSink()
    mav = new_mavlink(sink, 255, 190)
    mav.command_long_send(1, 1, command, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, param2,
                          0, 0, 0, 0, 0)
    return b"".join(sink.drain())


@contextmanager
def _served(flavor: str) -> Iterator[Server]:
    base = free_udp_ports(1) if flavor == "px4" else free_tcp_ports(1)
    srv = Server(ServeOptions(vehicles=1, flavor=flavor, base_port=base, quiet=True))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    try:
        yield srv
    finally:
        srv.stop()
        th.join(5)
        srv.close()


def _udp() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.05)
    return s


def _acks(sock: socket.socket, want: int, within_s: float) -> int:
    """COMMAND_ACKs of MAV_CMD_REQUEST_MESSAGE received on ``sock`` until ``want`` of them
    or ``within_s`` wall seconds."""
    parser = new_mavlink(None, 255, 190)
    n = 0
    t_end = time.monotonic() + within_s
    while n < want and time.monotonic() < t_end:
        try:
            data = sock.recv(65536)
        except (TimeoutError, BlockingIOError):
            continue
        n += sum(1 for m in parser.parse_buffer(data) or ()
                 if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_REQUEST_MESSAGE)
    return n


def _vehicle_addr(srv: Server) -> tuple[str, int]:
    return srv.links[0].sock.getsockname()


def _wait_bytes(v: Vehicle, n: int, within_s: float = 10.0) -> None:
    """Until the vehicle has received ``n`` bytes in all."""
    t_end = time.monotonic() + within_s
    while v.counters.rx_bytes < n and time.monotonic() < t_end:
        time.sleep(0.005)
    assert v.counters.rx_bytes == n


def test_a_3_byte_datagram_from_another_port_deafens_nobody():
    with _served("px4") as srv:
        addr = _vehicle_addr(srv)
        stray, gcs = _udp(), _udp()
        with stray, gcs:
            stray.sendto(b"\xfd\xff\x00", addr)  # the start of a 267-byte frame
            time.sleep(0.1)
            for i in range(5):
                gcs.sendto(_request(param2=i), addr)
            assert _acks(gcs, 5, within_s=3.0) == 5
        assert srv.fleet.vehicles[0].counters.truncated == 1


def test_a_truncated_frame_does_not_swallow_the_next_datagram():
    good = _request()
    with _served("px4") as srv:
        addr = _vehicle_addr(srv)
        with _udp() as gcs:
            gcs.sendto(good[:len(good) // 2], addr)
            gcs.sendto(good, addr)
            assert _acks(gcs, 1, within_s=3.0) == 1
        c = srv.fleet.vehicles[0].counters
        assert c.truncated == 1 and c.bad_crc == 0


def _hostile(rng: random.Random, good: bytes) -> tuple[int, bytes]:
    """A hostile datagram made of ``good`` (a whole frame) and its kind (0..4)."""
    kind = rng.randrange(5)
    if kind == 0:  # random bytes
        return kind, bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
    if kind == 1:  # a truncated frame
        return kind, good[:rng.randrange(1, len(good))]
    if kind == 2:  # a bit flipped (the CRC catches it)
        b = bytearray(good)
        i = rng.randrange(1, len(b))
        b[i] ^= 1 << rng.randrange(8)
        return kind, bytes(b)
    if kind == 3:  # a frame start with nothing behind it
        return kind, b"\xfd" + bytes((rng.randrange(256),)) + b"\x00" * rng.randrange(0, 4)
    return kind, good + good[:rng.randrange(1, len(good))]  # a whole frame, then a cut one


def test_recovery_after_fuzz_bursts_and_every_datagram_counted():
    """10 bursts of 300 hostile datagrams from 4 ports, each followed by one command from
    the ground station's port: every one is answered within 1 s."""
    rng = random.Random(16)
    good = _request(command=M.MAV_CMD_GET_MESSAGE_INTERVAL)  # the fuzz's own, acked apart
    rounds = 10
    with _served("px4") as srv:
        v = srv.fleet.vehicles[0]
        addr = _vehicle_addr(srv)
        senders = [_udp() for _ in range(4)]
        gcs = _udp()
        kinds = [0] * 5
        n_bytes = answered = 0
        try:
            for _ in range(rounds):
                for _ in range(3):  # paced so that the socket buffer never overflows
                    for _ in range(100):
                        kind, d = _hostile(rng, good)
                        rng.choice(senders).sendto(d, addr)
                        kinds[kind] += 1
                        n_bytes += len(d)
                    _wait_bytes(v, n_bytes)
                cmd = _request()
                gcs.sendto(cmd, addr)
                n_bytes += len(cmd)
                answered += _acks(gcs, 1, within_s=1.0)
        finally:
            for s in (*senders, gcs):
                s.close()
        assert answered == rounds
        c = v.counters
        assert c.rx_datagrams == sum(kinds) + rounds
        assert c.truncated >= kinds[1] + kinds[3] + kinds[4]  # every cut frame, at least
        assert c.bad_crc >= kinds[2] * 0.8 and c.junk_bytes > 0
        assert c.commands == kinds[4] + rounds  # the whole frames in the bursts, and ours
        assert c.handler_errors == 0


def test_signing_state_is_shared_by_every_sender_on_the_link():
    """A signed command replayed from another port is still refused as old."""
    key = "fp-flight test key"
    base = free_udp_ports(1)
    srv = Server(ServeOptions(vehicles=1, flavor="px4", base_port=base, quiet=True,
                              signing_key=key))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    try:
        v = srv.fleet.vehicles[0]
        addr = _vehicle_addr(srv)
        sink = FrameSink()
        mav = new_mavlink(sink, 255, 190)
        mav.signing.secret_key = signing_secret(key)
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = signing_timestamp(time.time())
        mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                              M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        signed = b"".join(sink.drain())
        gcs, replayer = _udp(), _udp()
        with gcs, replayer:
            gcs.sendto(signed, addr)
            assert _acks(gcs, 1, within_s=3.0) == 1
            replayer.sendto(signed, addr)
            _wait_bytes(v, 2 * len(signed))
            assert _acks(replayer, 1, within_s=0.5) == 0
        assert v.counters.bad_signature == 1
    finally:
        srv.stop()
        th.join(5)
        srv.close()


def test_tcp_garbage_on_one_connection_leaves_the_others_heard():
    with _served("ardupilot") as srv:
        port = srv.opts.port(0)
        bad = socket.create_connection(("127.0.0.1", port))
        gcs = socket.create_connection(("127.0.0.1", port))
        with bad, gcs:
            gcs.settimeout(0.05)
            bad.sendall(b"\xfd\xff\x00")  # an open frame on this connection's stream
            time.sleep(0.1)
            gcs.sendall(b"".join(_request(param2=i) for i in range(5)))
            assert _acks(gcs, 5, within_s=3.0) == 5
            # the same connection stays a stream: a frame split over two sends is whole
            good = _request()
            gcs.sendall(good[:10])
            time.sleep(0.1)
            gcs.sendall(good[10:])
            assert _acks(gcs, 1, within_s=3.0) == 1
