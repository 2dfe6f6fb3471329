"""RadioRelay between real UDP sockets: range, loss, latency, bandwidth, determinism."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from emulator.clock import ScaledWallClock, SimClock
from emulator.radio import RadioModel, RadioRelay, RelayThread

MS = 1_000_000


@pytest.fixture
def endpoints():
    socks = []
    for _ in range(3):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        socks.append(s)
    yield socks
    for s in socks:
        s.close()


def _relay(endpoints, model: RadioModel) -> RadioRelay:
    return RadioRelay({i: s.getsockname() for i, s in enumerate(endpoints)}, model)


def _drain(s: socket.socket) -> list[tuple[bytes, tuple]]:
    out = []
    while True:
        try:
            out.append(s.recvfrom(65536))
        except BlockingIOError:
            return out


def test_delivers_in_range_after_latency_from_the_senders_relay_address(endpoints):
    a, b, c = endpoints
    with _relay(endpoints, RadioModel(range_m=10.0, latency_s=0.02, bandwidth=None)) as r:
        pos = {0: np.zeros(3), 1: np.array([8.0, 0, 0]), 2: np.array([30.0, 0, 0])}
        a.sendto(b"to-b", r.address_for(1))
        a.sendto(b"to-c", r.address_for(2))
        a.sendto(b"to-self", r.address_for(0))
        assert r.step(0, pos) == 0  # latency not elapsed
        assert r.step(10 * MS, pos) == 0 and r.in_flight == 1
        assert r.step(20 * MS, pos) == 1
        got = _drain(b)
        assert [(d, addr) for d, addr in got] == [(b"to-b", r.address_for(0))]
        assert _drain(c) == [] and _drain(a) == []
        drops = r.dropped()
        assert drops["out_of_range"] == 1 and drops["self"] == 1
        assert r.peers_of(1) == [r.address_for(0), r.address_for(2)]


def test_unknown_sender_and_missing_positions_are_dropped(endpoints):
    with _relay(endpoints, RadioModel(range_m=10.0, latency_s=0.0)) as r:
        stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stranger.bind(("127.0.0.1", 0))
        stranger.sendto(b"hi", r.address_for(1))
        endpoints[0].sendto(b"x", r.address_for(1))
        assert r.step(0, {0: np.zeros(3)}) == 0  # drone 1 has no position: no range known
        stranger.close()
        assert r.unknown_sender == 1 and r.dropped()["out_of_range"] == 1


def test_bandwidth_spreads_delivery_and_overflowing_queue_drops(endpoints):
    a, b, _ = endpoints
    model = RadioModel(latency_s=0.0, bandwidth=10_000.0, max_queue_s=0.5)
    with _relay(endpoints, model) as r:
        for _ in range(10):
            a.sendto(b"x" * 1000, r.address_for(1))  # 0.1 s of airtime each
        r.step(0, {})
        deliveries = []
        for t in range(0, 1001, 50):
            deliveries.append(r.step(t * MS, {}))
        assert r.dropped()["queue_full"] == 4  # waits of 0.6 .. 0.9 s exceed 0.5 s
        assert sum(deliveries) == 6
        first = next(i for i, n in enumerate(deliveries) if n)
        assert first * 50 >= 100  # the first datagram needed its airtime
        assert max(deliveries) <= 1
        assert len(_drain(b)) == 6


def _lossy_run(endpoints, seed: int) -> list[tuple[int, int, bytes]]:
    model = RadioModel(loss=0.3, latency_s=0.01, bandwidth=50_000.0, seed=seed)
    clock = SimClock()
    out = []
    with _relay(endpoints, model) as r:
        for tick in range(40):
            for i, s in enumerate(endpoints):
                for j in range(3):
                    if j != i:
                        s.sendto(f"{tick}:{i}->{j}".encode() * 5, r.address_for(j))
            clock.advance(20 * MS)
            pos = np.array([[0.0, 0, 0], [5.0, 0, 0], [10.0, 0, 0]])
            r.step(clock.now_ns(), pos)
            for j, s in enumerate(endpoints):
                out += [(tick, j, d) for d, _ in _drain(s)]
        r.step(clock.now_ns() + 10**9, {})
        for j, s in enumerate(endpoints):
            out += [(99, j, d) for d, _ in _drain(s)]
    return out


def test_lockstep_is_deterministic_for_a_seed(endpoints):
    one = _lossy_run(endpoints, seed=7)
    two = _lossy_run(endpoints, seed=7)
    other = _lossy_run(endpoints, seed=8)
    assert one == two
    assert one != other
    assert 0.6 * 240 < len(one) < 0.8 * 240  # 30 % loss


def test_relay_thread_forwards_in_real_time(endpoints):
    a, b, _ = endpoints
    b.setblocking(True)
    b.settimeout(2.0)
    with _relay(endpoints, RadioModel(latency_s=0.05)) as r:
        with RelayThread(r, ScaledWallClock(), lambda: {}) as th:
            t0 = time.monotonic()
            a.sendto(b"ping", r.address_for(1))
            data, addr = b.recvfrom(100)
            dt = time.monotonic() - t0
        assert th.error is None
        assert data == b"ping" and addr == r.address_for(0)
        assert 0.045 <= dt < 1.0


def test_model_rejects_bad_parameters():
    for kw in ({"range_m": 0.0}, {"range_m": float("nan")}, {"loss": 1.5},
               {"latency_s": -1.0}, {"bandwidth": 0.0}):
        with pytest.raises(ValueError):
            RadioModel(**kw)
    assert RadioModel(range_m=None).in_range(None, None)
    assert RadioModel.of("unlimited").range_m is None
    assert RadioModel.of(20, 0.1, 0.01, 5e5, 3) == RadioModel(20.0, 0.1, 0.01, 5e5, seed=3)
    with pytest.raises(ValueError):
        RadioModel.of("far")
    assert not RadioModel(range_m=5.0).in_range(np.zeros(3), np.array([np.nan, 0, 0]))
