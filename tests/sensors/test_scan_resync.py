"""One forged scan must not blind the scan source (issue 16 item 4), over real UDP.

An empty scan with a valid CRC and a sequence number 60,000 ahead made
``UdpScanSource`` drop every genuine scan after it as "late". Now it is one outlier; a
sender that really restarts (from seq 0) is followed after a few scans; a forged run sent
while the genuine stream keeps arriving never takes the stream over.
"""

from __future__ import annotations

import socket
import time
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emulator.sensors.stream import HEADER, ScanSender, encode_scan
from fp_flight.perception.scan import Scan
from fp_flight.perception.scan_assembler import ScanAssembler, ScanSourceStats
from fp_flight.perception.scan_source import UdpScanSource

PERIOD_S = 0.1  # a 10 Hz LiDAR
STAMP0 = 5_000_000_000


def _points(k: int, n: int = 3000) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(k)
    pts = rng.uniform(-10, 10, (n, 3)).astype(np.float32)
    return pts, np.sort(rng.uniform(0, PERIOD_S, n)).astype(np.float32)


def _stamp(k: int) -> int:
    return STAMP0 + k * int(PERIOD_S * 1e9)


def _drain(src: UdpScanSource, until: float) -> list[Scan]:
    got: list[Scan] = []
    while time.monotonic() < until:
        got += src.poll()
        time.sleep(0.005)
    return got


def _genuine(tx: ScanSender, src: UdpScanSource, ks: range, got: list[Scan]) -> None:
    """Send genuine scans ``ks`` at the LiDAR's rate (multi-datagram: chunks), collecting."""
    for k in ks:
        tx.send(*_points(k), stamp_ns=_stamp(k))
        got += _drain(src, time.monotonic() + PERIOD_S)


@pytest.mark.parametrize("forged_stamp", ["next", "far_future", "zero"])
def test_one_forged_far_ahead_scan_does_not_blind_the_source(forged_stamp: str) -> None:
    k0 = 1000
    with UdpScanSource(("127.0.0.1", 0), drone=0) as src, \
            ScanSender(("127.0.0.1", src.port), drone=0, max_datagram=8000) as tx, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
        tx.seq = k0
        got: list[Scan] = []
        _genuine(tx, src, range(5), got)
        assert [s.stamp_ns for s in got] == [_stamp(k) for k in range(5)]
        stamp = {"next": _stamp(5), "far_future": 2**62, "zero": 0}[forged_stamp]
        (forged,) = encode_scan(np.zeros((0, 3)), np.zeros(0), stamp, drone=0,
                                seq=k0 + 5 + 60_000)
        attacker.sendto(forged, ("127.0.0.1", src.port))
        time.sleep(0.02)
        after: list[Scan] = []
        _genuine(tx, src, range(5, 15), after)
        after += _drain(src, time.monotonic() + 0.2)
        stats = src.stats
    assert all(len(s) > 0 for s in after), "the forged empty scan was delivered"
    assert [s.stamp_ns for s in after] == [_stamp(k) for k in range(5, 15)]
    assert stats.outliers == 1 and stats.resyncs == 0 and stats.late == 0
    assert stats.scans == 15


def test_a_restarted_sender_is_followed_within_a_few_scans() -> None:
    with UdpScanSource(("127.0.0.1", 0), drone=3) as src:
        got: list[Scan] = []
        with ScanSender(("127.0.0.1", src.port), drone=3, max_datagram=8000) as tx:
            tx.seq = 50
            _genuine(tx, src, range(5), got)
        time.sleep(0.5)  # the driver restarts: a new sender, from seq 0
        with ScanSender(("127.0.0.1", src.port), drone=3, max_datagram=8000) as tx:
            assert tx.seq == 0
            _genuine(tx, src, range(20, 28), got)
        got += _drain(src, time.monotonic() + 0.2)
        stats = src.stats
    stamps = [s.stamp_ns for s in got]
    assert stamps[:5] == [_stamp(k) for k in range(5)]
    restarted = stamps[5:]
    assert restarted == [_stamp(k) for k in range(22, 28)]  # from its third scan on
    assert stats.resyncs == 1 and stats.outliers == 2


def test_a_forged_run_never_takes_over_a_live_stream() -> None:
    with UdpScanSource(("127.0.0.1", 0), drone=0) as src, \
            ScanSender(("127.0.0.1", src.port), drone=0, max_datagram=8000) as tx, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
        got: list[Scan] = []
        fake = 90_000
        for k in range(12):
            tx.send(*_points(k), stamp_ns=_stamp(k))
            for _ in range(4):  # a burst of a forged "restarted" stream between scans
                attacker.sendto(encode_scan(*_points(fake, 10), _stamp(fake), seq=fake)[0],
                                ("127.0.0.1", src.port))
                fake += 1
            got += _drain(src, time.monotonic() + PERIOD_S)
        got += _drain(src, time.monotonic() + 0.2)
        stats = src.stats
    assert [s.stamp_ns for s in got] == [_stamp(k) for k in range(12)]
    assert stats.resyncs == 0 and stats.outliers == 48


def _feed(asm: ScanAssembler, k: int, seq: int, stamp: int, now_s: float) -> list[Scan]:
    grams = encode_scan(*_points(k, 300), stamp, seq=seq, max_datagram=2000)
    return [s for g in grams if (s := asm.feed(g, now_s)) is not None]


def test_the_sensor_rate_guards_the_first_scans_and_in_window_forgeries() -> None:
    stats = ScanSourceStats()
    asm = ScanAssembler(stats, drone=0, period_s=PERIOD_S)  # the agent: 1 / sensor.rate
    got = _feed(asm, 0, 7, _stamp(0), 0.0)
    # forged scans in the sequence window with stamps off the stream's line: outliers
    for seq, stamp in ((8, _stamp(70)), (9, 2**62), (6, _stamp(0) - 10**9), (8, 0)):
        assert _feed(asm, 99, seq, stamp, 0.01) == []
    for k in range(1, 20):
        got += _feed(asm, k, 7 + k, _stamp(k), k * PERIOD_S)
    assert [s.stamp_ns for s in got] == [_stamp(k) for k in range(20)]
    assert stats.outliers == 4 and stats.resyncs == 0


def test_a_sensor_faster_than_the_mission_says_is_followed_after_one_resync() -> None:
    stats = ScanSourceStats()
    asm = ScanAssembler(stats, drone=0, period_s=0.1)  # the mission says 10 Hz ...
    got = []
    for k in range(20):  # ... the sensor runs at 25 Hz
        got += _feed(asm, k, k, STAMP0 + k * 40_000_000, k * 0.04)
    # lost until it has been re-synced to (the third of a run after QUIET_MIN_S), then kept
    stamps = [s.stamp_ns for s in got]
    first = next(k for k in range(2, 20) if STAMP0 + k * 40_000_000 in stamps)
    assert first * 0.04 <= 0.35
    assert stamps[-(20 - first):] == [STAMP0 + k * 40_000_000 for k in range(first, 20)]
    assert stats.resyncs == 1


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 6), st.integers(-2, 8), st.integers(0, 2),
                          st.integers(1, 2), st.integers(0, 6), st.integers(0, 6),
                          st.integers(0, 3), st.floats(0, 5)), max_size=60),
       st.sampled_from([None, 0.1]))
def test_valid_crc_forgeries_in_any_order_never_raise(grams, period) -> None:
    """Well-formed datagrams with any sequence, stamp, chunk layout and arrival time."""
    stats = ScanSourceStats()
    asm = ScanAssembler(stats, period_s=period)
    for seq, stamp_k, index, count, total, first, n, now in grams:
        body = np.zeros((n, 4), "<f4").tobytes()
        head = (b"FPSC", 1, 0, 0, seq, index, count, _stamp(stamp_k), total, first)
        crc = zlib.crc32(body, zlib.crc32(HEADER.pack(*head, 0)))
        asm.feed(HEADER.pack(*head, crc) + body, now)
    assert stats.datagrams == len(grams)
