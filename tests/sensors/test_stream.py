"""Scan transport: emulator ScanSender -> fp_flight UdpScanSource over real UDP sockets,
and the reassembler's handling of corrupt, truncated, foreign, duplicate and late data."""

from __future__ import annotations

import socket
import struct
import time
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emulator.sensors import Lidar, LidarConfig, pose_matrix
from emulator.sensors.stream import HEADER, ScanSender, encode_scan, scan_port
from emulator.world import make_hall
from fp_flight.errors import BadInput
from fp_flight.perception.scan import Scan
from fp_flight.perception.scan_assembler import ScanAssembler, ScanSourceStats
from fp_flight.perception.scan_source import QueueScanSource, UdpScanSource, open_scan_source


def _scan(n: int = 20_000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-10, 10, (n, 3)).astype(np.float32)
    return pts, np.sort(rng.uniform(0, 0.1, n)).astype(np.float32)


def _wait(src: UdpScanSource, want: int, timeout: float = 5.0) -> list[Scan]:
    got: list[Scan] = []
    end = time.monotonic() + timeout
    while len(got) < want and time.monotonic() < end:
        got += src.poll()
        time.sleep(0.005)
    return got


def test_header_is_the_documented_36_bytes() -> None:
    assert HEADER.size == 36
    assert scan_port(3) == 7403
    grams = encode_scan(*_scan(20_000), stamp_ns=5, drone=1, seq=9)
    assert len(grams) == 6 and all(len(g) <= 60_000 for g in grams)
    magic, version, flags, drone, seq, idx, count, stamp, total, first, _ = HEADER.unpack_from(
        grams[1]
    )
    assert (magic, version, flags, drone, seq, idx, count, stamp, total) == (
        b"FPSC", 1, 0, 1, 9, 1, 6, 5, 20_000)
    assert first == (60_000 - 36) // 16


def test_udp_round_trip_of_lidar_scans_over_a_real_socket() -> None:
    lidar = Lidar(LidarConfig(), make_hall().scene)
    with UdpScanSource(("127.0.0.1", 0)) as src, ScanSender(("127.0.0.1", src.port), drone=2) as tx:
        sent = []
        for k in range(3):
            pts, times = lidar.scan(pose_matrix(9.0, 18.0, 1.5, yaw=0.2 * k))
            tx.send(pts, times, stamp_ns=100_000_000 * k)
            sent.append((pts, times))
        tx.send(np.zeros((0, 3)), np.zeros(0), stamp_ns=300_000_000)  # an empty scan too
        got = _wait(src, 4)
        stats = src.stats
    assert len(got) == 4
    for scan, (pts, times), k in zip(got, sent, range(3), strict=False):
        assert scan.stamp_ns == 100_000_000 * k and scan.sensor_id == 2
        np.testing.assert_array_equal(scan.points, pts)
        np.testing.assert_array_equal(scan.times, times)
    assert len(got[3]) == 0 and got[3].stamp_ns == 300_000_000
    assert stats.scans == 4 and stats.dropped == 0
    assert stats.datagrams == tx.datagrams_sent


def test_bad_datagrams_over_the_socket_are_dropped_and_counted() -> None:
    pts, times = _scan(5000)
    with UdpScanSource("udp://127.0.0.1:0") as src:
        grams = encode_scan(pts, times, stamp_ns=1, drone=0, seq=0, max_datagram=20_000)
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        target = ("127.0.0.1", src.port)
        flipped = bytearray(grams[0])
        flipped[100] ^= 0xFF
        for junk in (b"", b"x", b"hello world" * 10, bytes(flipped), grams[1][:-5],
                     b"FPSC" + bytes(40)):
            s.sendto(junk, target)
        for g in grams:
            s.sendto(g, target)
        got = _wait(src, 1)
        time.sleep(0.1)
        stats = src.stats
        s.close()
    assert len(got) == 1
    np.testing.assert_array_equal(got[0].points, pts)
    # b"" may or may not arrive as a datagram; the rest must be counted
    assert stats.foreign >= 3  # "x", the text, and a zero header (version 0)
    assert stats.corrupt == 2  # the flipped byte (CRC) and the truncated chunk


def _feed_all(asm: ScanAssembler, grams: list[bytes]) -> list[Scan]:
    return [s for g in grams if (s := asm.feed(g)) is not None]


def test_assembler_counts_every_kind_of_drop() -> None:
    stats = ScanSourceStats()
    asm = ScanAssembler(stats, drone=0)
    pts, times = _scan(1000)
    a = encode_scan(pts, times, 10, drone=0, seq=0, max_datagram=4000)
    b = encode_scan(pts, times, 20, drone=0, seq=1, max_datagram=4000)
    assert len(a) == 5
    assert _feed_all(asm, a[:2] + a[3:]) == []  # one chunk of scan 0 missing
    assert _feed_all(asm, [a[0]]) == []  # a duplicate
    out = _feed_all(asm, b)  # scan 1 completes: scan 0 is given up
    assert [s.stamp_ns for s in out] == [20]
    assert _feed_all(asm, [a[2]]) == []  # the missing chunk arrives too late
    assert _feed_all(asm, [b[0]]) == []  # late: scan 1 was already delivered
    other = encode_scan(pts, times, 30, drone=7, seq=2)  # another drone
    wrong_version = bytearray(b[0])
    wrong_version[4] = 9
    assert _feed_all(asm, other + [bytes(wrong_version)]) == []
    assert (stats.incomplete, stats.duplicate, stats.late, stats.foreign, stats.scans) == (
        1, 1, 2, 2, 1)


def test_assembler_rejects_inconsistent_but_crc_valid_chunks() -> None:
    stats = ScanSourceStats()
    asm = ScanAssembler(stats)

    def forged(index: int, count: int, total: int, first: int, n: int, seq: int = 5) -> bytes:
        body = bytes(16 * n)
        head = (b"FPSC", 1, 0, 0, seq, index, count, 7, total, first)
        crc = zlib.crc32(body, zlib.crc32(HEADER.pack(*head, 0)))
        return HEADER.pack(*head, crc) + body

    assert asm.feed(forged(0, 1, 10, 5, 10)) is None  # runs past total
    assert asm.feed(forged(3, 2, 10, 0, 5)) is None  # index >= count
    assert asm.feed(forged(0, 2, 10, 0, 5)) is None
    assert asm.feed(forged(1, 2, 10, 0, 5)) is None  # overlaps instead of tiling
    assert asm.feed(forged(0, 2, 10, 0, 5)) is None  # late: scan 5 was given up
    assert asm.feed(forged(0, 2, 10, 0, 5, seq=6)) is None
    assert asm.feed(forged(1, 3, 10, 5, 5, seq=6)) is None  # disagrees on the chunk count
    assert stats.corrupt == 4 and stats.late == 1 and stats.scans == 0


def test_nan_points_are_removed_and_counted() -> None:
    stats = ScanSourceStats()
    pts, times = _scan(100)
    pts[[3, 50]] = np.nan
    times[7] = np.inf
    (scan,) = _feed_all(ScanAssembler(stats), encode_scan(pts, times, 0))
    assert len(scan) == 97 and np.all(np.isfinite(scan.points)) and np.all(np.isfinite(scan.times))
    assert stats.nonfinite_points == 3


def test_sender_restart_is_followed_after_a_few_scans_and_pending_limit() -> None:
    stats = ScanSourceStats()
    asm = ScanAssembler(stats, max_pending=2)
    pts, times = _scan(300)
    t = 0.0
    for k in range(5):  # a stream at 10 Hz ...
        t += 0.1
        (scan,) = _feed_all_at(asm, encode_scan(pts, times, k, seq=100_000 + k), t)
    t += 1.0  # ... stops; the sender restarts from seq 0 (its stamps start anew, too)
    got = []
    for k in range(5):
        t += 0.1
        got += _feed_all_at(asm, encode_scan(pts, times, 7 + k, seq=k), t)
    assert [s.stamp_ns for s in got] == [9, 10, 11]  # followed from its third scan
    assert stats.resyncs == 1 and stats.outliers == 2
    for seq in (5, 6, 7):  # three partial scans, two may wait
        asm.feed(encode_scan(pts, times, 20 + seq, seq=seq, max_datagram=1000)[0], t)
    assert stats.incomplete == 1
    asm.flush()
    assert stats.incomplete == 3


def _feed_all_at(asm: ScanAssembler, grams: list[bytes], now_s: float) -> list[Scan]:
    return [s for g in grams if (s := asm.feed(g, now_s)) is not None]


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200), st.integers(0, 2000), st.integers(0, 255))
def test_assembler_never_raises_on_mangled_bytes(junk: bytes, pos: int, xor: int) -> None:
    asm = ScanAssembler(ScanSourceStats())
    good = encode_scan(*_scan(50), stamp_ns=1, max_datagram=400)
    asm.feed(junk)
    for g in good:
        m = bytearray(g)
        if pos < len(m):
            m[pos] ^= xor
        asm.feed(bytes(m[: max(0, len(m) - pos // 100)]))


def test_queue_source_and_overflow() -> None:
    q = QueueScanSource(maxlen=2)
    for k in range(3):
        q.push(Scan(k, np.zeros((1, 3), np.float32), np.zeros(1, np.float32)))
    assert [s.stamp_ns for s in q.poll()] == [1, 2]
    assert q.poll() == []
    assert q.stats.overflow == 1 and q.stats.scans == 2


def test_open_scan_source_urls() -> None:
    src = open_scan_source("udp://127.0.0.1:0?drone=3")
    try:
        assert isinstance(src, UdpScanSource) and src.port > 0
    finally:
        src.close()
    for bad in ("tcp://x:1", "udp://nohost", "mcap://", "udp://127.0.0.1:0?drone=x"):
        with pytest.raises(BadInput):
            open_scan_source(bad)
    with pytest.raises(BadInput, match="cannot open"):
        open_scan_source("mcap:///no/such/file.mcap?drone=0")


def test_struct_layout_matches_the_receiver() -> None:
    from fp_flight.perception import scan_assembler

    assert scan_assembler.HEADER.format == HEADER.format
    assert struct.calcsize(HEADER.format) == 36
