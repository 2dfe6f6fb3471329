"""Connection strings and the non-blocking transports over real sockets and a pty."""

import os
import socket

import pytest

from fp_flight.clock import ManualClock
from fp_flight.errors import BadInput
from fp_flight.vehicle.transport import (
    DEFAULT_BAUD,
    Endpoint,
    PipeTransport,
    open_transport,
    parse_url,
)


@pytest.mark.parametrize("url, expected", [
    ("udpin://0.0.0.0:14540", Endpoint("udpin", "0.0.0.0", 14540)),
    ("udp://:14540", Endpoint("udpin", "0.0.0.0", 14540)),
    ("udpout://10.0.0.2:14580", Endpoint("udpout", "10.0.0.2", 14580)),
    ("tcp://127.0.0.1:5760", Endpoint("tcp", "127.0.0.1", 5760)),
    ("TCP://localhost:5770", Endpoint("tcp", "localhost", 5770)),
    ("serial:///dev/ttyACM0:921600", Endpoint("serial", device="/dev/ttyACM0", baud=921600)),
    ("serial:///dev/ttyUSB1", Endpoint("serial", device="/dev/ttyUSB1", baud=DEFAULT_BAUD)),
])
def test_parse_good(url, expected):
    assert parse_url(url) == expected


@pytest.mark.parametrize("url, words", [
    ("14540", "scheme"),
    ("udpin:0.0.0.0:14540", "scheme"),
    ("http://host:80", "unknown scheme"),
    ("udpin://0.0.0.0", "host:port"),
    ("udpin://0.0.0.0:abc", "not a number"),
    ("tcp://127.0.0.1:70000", "outside"),
    ("serial://dev/ttyACM0:57600", "serial:///dev"),
    ("serial:///dev/ttyACM0:12345", "unsupported baud"),
])
def test_parse_bad_is_one_line(url, words):
    with pytest.raises(BadInput) as err:
        parse_url(url)
    msg = str(err.value)
    assert words in msg and url in msg and "\n" not in msg


def test_open_unopenable_is_bad_input(tmp_path):
    with pytest.raises(BadInput, match="cannot open"):
        open_transport(f"serial://{tmp_path}/nope:57600")
    regular = tmp_path / "file"
    regular.write_text("x")
    with pytest.raises(BadInput, match="not a serial device"):
        open_transport(f"serial://{regular}:57600")


def test_busy_udp_port_is_bad_input():
    first = open_transport("udpin://127.0.0.1:0")
    with pytest.raises(BadInput, match="cannot open"):
        open_transport(f"udpin://127.0.0.1:{first.local_port}")
    first.close()


def test_pipe_pair_carries_bytes_in_order():
    a, b = PipeTransport.pair()
    assert b.recv() == b""
    a.send(b"abc")
    a.send(b"def")
    assert b.recv() == b"abcdef"
    assert b.recv() == b""
    b.send(b"x")
    assert a.recv() == b"x"
    b.close()
    a.send(b"lost")
    assert a.stats.send_errors == 1


def _datagrams(t, want: int = 1) -> list:
    got: list = []
    for _ in range(2000):
        got += t.recv_datagrams()
        if len(got) >= want:
            break
        os.sched_yield()
    return got


def test_udpin_hands_over_datagrams_and_answers_only_the_adopted_sender():
    t = open_transport("udpin://127.0.0.1:0")
    port = t.local_port
    t.send(b"nobody yet")
    assert t.stats.dropped_no_peer == 1
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    peer.settimeout(2.0)
    peer.sendto(b"hel", ("127.0.0.1", port))
    peer.sendto(b"lo", ("127.0.0.1", port))
    got = _datagrams(t, 2)
    assert got == [(b"hel", peer.getsockname()), (b"lo", peer.getsockname())]  # not joined
    t.send(b"not adopted yet")
    assert t.stats.dropped_no_peer == 2  # hearing a sender does not redirect our output
    t.adopt(got[0][1])
    t.send(b"reply")
    assert peer.recvfrom(100)[0] == b"reply"
    peer.close()
    t.close()


def test_udpout_sends_to_the_remote():
    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind(("127.0.0.1", 0))
    server.settimeout(2.0)
    t = open_transport(f"udpout://127.0.0.1:{server.getsockname()[1]}")
    t.send(b"ping")
    data, addr = server.recvfrom(100)
    assert data == b"ping"
    server.sendto(b"pong", addr)
    got = _datagrams(t)
    assert [d for d, _ in got] == [b"pong"]
    t.adopt(("127.0.0.1", 9))  # the remote is fixed
    t.send(b"again")
    assert server.recvfrom(100)[0] == b"again"
    server.close()
    t.close()


def test_tcp_connects_and_reconnects():
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    server.settimeout(2.0)
    port = server.getsockname()[1]
    clock = ManualClock()
    t = open_transport(f"tcp://127.0.0.1:{port}", clock)
    conn, _ = server.accept()
    for _ in range(1000):
        if t.connected:
            break
    assert t.connected
    t.send(b"hi")
    conn.settimeout(2.0)
    assert conn.recv(10) == b"hi"
    conn.sendall(b"yo")
    got = b""
    for _ in range(2000):
        got += t.recv()
        if got:
            break
    assert got == b"yo"
    conn.close()  # server drops us
    for _ in range(2000):
        t.recv()
        if not t.connected:
            break
    assert not t.connected
    t.send(b"dropped")
    assert t.stats.send_errors >= 1
    clock.advance(1_100_000_000)  # retry period passes on the given clock
    t.recv()
    conn2, _ = server.accept()
    for _ in range(1000):
        if t.connected:
            break
    assert t.connected and t.stats.reconnects >= 1
    conn2.close()
    server.close()
    t.close()


def test_serial_over_a_pty():
    master, slave = os.openpty()
    name = os.ttyname(slave)
    t = open_transport(f"serial://{name}:115200")
    os.write(master, b"\xfe\x09bytes")
    got = b""
    for _ in range(2000):
        got += t.recv()
        if len(got) >= 7:
            break
    assert got == b"\xfe\x09bytes"
    t.send(b"out")
    assert os.read(master, 10) == b"out"
    t.close()
    os.close(master)
    os.close(slave)
