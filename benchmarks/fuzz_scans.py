"""Fuzz the scan port: hostile datagrams interleaved with a genuine scan stream, over UDP.

A :class:`~fp_flight.perception.scan_source.UdpScanSource` on 127.0.0.1 receives a
genuine 20 Hz stream (``ScanSender``, several chunks per scan; every 10th scan carries
NaN/inf points, as a buggy driver might) and, between its scans, ``--datagrams`` hostile
ones: random bytes, wrong magic, wrong version, bad CRC, valid-CRC forgeries with absurd
counts and totals, scans far ahead/behind in sequence (single and in runs of a forged
"restarted" stream), replayed (duplicate) genuine chunks, overlapping chunks, huge
announced totals, and valid-CRC scans of NaN/inf points. Prints what was sent, what the
source counted per drop reason, crashes (the receiver thread died or raised), and the
genuine scans delivered vs sent; checks that no delivered point is NaN/inf and that the
delivered scans integrate into a voxel map with finite results (the source removes
non-finite points, ``fp_flight/perception/filters.py`` drops them again before odometry
and map). The source is told the sensor's rate, as the agent tells it (``--unknown-rate``:
not). Exit 1 if a check fails.

    .venv/bin/python benchmarks/fuzz_scans.py [--datagrams 20000] [--scans 300] [--seed 0]
"""

from __future__ import annotations

import argparse
import collections
import socket
import sys
import time
import zlib

import numpy as np

from emulator.sensors.stream import HEADER, ScanSender, encode_scan
from fp_flight.perception import UNKNOWN, VoxelMap, filter_scan
from fp_flight.perception.scan import Scan
from fp_flight.perception.scan_assembler import MAX_POINTS
from fp_flight.perception.scan_source import UdpScanSource

PERIOD_S = 0.05  # the genuine stream: 20 Hz
STAMP0 = 1_000_000_000
KINDS = ("random_bytes", "wrong_magic", "wrong_version", "bad_crc", "absurd_counts",
         "seq_jump", "forged_run", "duplicate_chunk", "overlapping_chunks", "huge_total",
         "nonfinite_points")


def _pack(drone: int, seq: int, index: int, count: int, stamp: int, total: int, first: int,
          body: bytes, magic: bytes = b"FPSC", version: int = 1) -> bytes:
    """A datagram with a valid CRC over whatever fields it is given."""
    head = (magic, version, 0, drone & 0xFFFF, seq & 0xFFFFFFFF, index & 0xFFFF,
            count & 0xFFFF, stamp, total & 0xFFFFFFFF, first & 0xFFFFFFFF)
    crc = zlib.crc32(body, zlib.crc32(HEADER.pack(*head, 0)))
    return HEADER.pack(*head, crc) + body


def _genuine_points(k: int, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    pts = rng.uniform(-8, 8, (n, 3)).astype(np.float32)
    times = np.sort(rng.uniform(0, PERIOD_S, n)).astype(np.float32)
    if k % 10 == 9:  # a buggy driver: NaN and inf among the points
        bad = rng.choice(n, n // 20, replace=False)
        pts[bad[: len(bad) // 2], rng.integers(0, 3)] = np.nan
        pts[bad[len(bad) // 2:], 0] = np.inf
    return pts, times


class Hostile:
    """Makes hostile datagrams of each kind; ``last`` holds the genuine stream's last
    datagrams (for replays) and sequence."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.last: list[bytes] = []
        self.genuine_seq = 0
        self.run_seq = int(rng.integers(1 << 20, 1 << 31))

    def make(self, kind: str) -> list[bytes]:
        r = self.rng
        rnd = int(r.integers(0, 1 << 32))
        stamp = int(r.choice([0, -1, 2**62, STAMP0 + int(r.integers(0, 10**10))]))
        if kind == "random_bytes":
            return [r.bytes(int(r.integers(0, 1500)))]
        if kind == "wrong_magic":
            return [b"FPSX" + r.bytes(int(r.integers(32, 400)))]
        if kind == "wrong_version":
            return [_pack(0, rnd, 0, 1, stamp, 0, 0, b"", version=int(r.integers(2, 256)))]
        if kind == "bad_crc":
            g = bytearray(self.last[int(r.integers(len(self.last)))] if self.last else
                          _pack(0, rnd, 0, 1, stamp, 0, 0, b""))
            g[int(r.integers(len(g)))] ^= 1 << int(r.integers(8))
            return [bytes(g)]
        if kind == "absurd_counts":
            count = int(r.integers(1, 1 << 16))
            return [_pack(int(r.integers(0, 3)), rnd, int(r.integers(0, 1 << 16)), count, stamp,
                          int(r.integers(0, 1 << 32)), int(r.integers(0, 1 << 32)),
                          bytes(16 * int(r.integers(0, 60))))]
        if kind == "seq_jump":
            seq = self.genuine_seq + int(r.choice([60_000, -60_000, 1 << 31, 257, -257, -1]))
            return encode_scan(np.zeros((0, 3)), np.zeros(0), max(stamp, 0), seq=seq)
        if kind == "forged_run":  # a "restarted" stream trying to take over
            self.run_seq += 1
            return encode_scan(r.uniform(-5, 5, (20, 3)), np.zeros(20),
                               STAMP0 + self.run_seq * 50_000_000, seq=self.run_seq)
        if kind == "duplicate_chunk":
            return [self.last[int(r.integers(len(self.last)))]] if self.last else []
        if kind == "overlapping_chunks":
            body = r.uniform(-5, 5, (30, 4)).astype("<f4").tobytes()
            return [_pack(0, rnd, 0, 2, stamp, 40, 0, body), _pack(0, rnd, 1, 2, stamp, 40, 10,
                                                                   body)]
        if kind == "huge_total":
            total = int(r.choice([MAX_POINTS, MAX_POINTS + 1, 0xFFFFFFFF]))
            return [_pack(0, rnd, 0, 0xFFFF, stamp, total, total - 1, bytes(16))]
        if kind == "nonfinite_points":
            xyzt = np.full((40, 4), np.nan, "<f4")
            xyzt[::2] = np.inf
            seq = self.genuine_seq + int(r.choice([1, 2, 60_000]))
            return [_pack(0, seq, 0, 1, max(stamp, 0), 40, 0, xyzt.tobytes())]
        raise ValueError(kind)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--datagrams", type=int, default=20_000, help="hostile datagrams")
    ap.add_argument("--scans", type=int, default=300, help="genuine scans (20 Hz)")
    ap.add_argument("--points", type=int, default=2000, help="points per genuine scan")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--unknown-rate", action="store_true",
                    help="do not tell the source the sensor's rate (it learns the period)")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    hostile = Hostile(rng)
    sent: collections.Counter[str] = collections.Counter()
    got: list[Scan] = []
    per_scan = max(1, args.datagrams // args.scans)
    with UdpScanSource(("127.0.0.1", 0), drone=0) as src, \
            ScanSender(("127.0.0.1", src.port), drone=0, max_datagram=8000) as tx, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
        if not args.unknown_rate:  # as the agent does, from the mission's sensor.rate
            src.expect_rate(1.0 / PERIOD_S)
        target = ("127.0.0.1", src.port)
        attacker.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 22)
        genuine_stamps = []
        t0 = time.monotonic()
        hostile_left = args.datagrams
        for k in range(args.scans):
            pts, times = _genuine_points(k, rng, args.points)
            stamp = STAMP0 + k * int(PERIOD_S * 1e9)
            hostile.genuine_seq = tx.seq
            hostile.last = encode_scan(pts, times, stamp, seq=tx.seq, max_datagram=8000)
            tx.send(pts, times, stamp)
            genuine_stamps.append(stamp)
            sent["genuine"] += len(hostile.last)
            n = min(per_scan if k < args.scans - 1 else hostile_left, hostile_left)
            for _ in range(n):
                kind = KINDS[int(rng.integers(len(KINDS)))]
                for g in hostile.make(kind):
                    attacker.sendto(g, target)
                    sent[kind] += 1
                hostile_left -= 1
            got += src.poll()
            time.sleep(max(0.0, t0 + (k + 1) * PERIOD_S - time.monotonic()))
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            got += src.poll()
            time.sleep(0.01)
        alive = src._thread.is_alive()
        stats = src.stats
    n_hostile = sum(v for k, v in sent.items() if k != "genuine")
    print(f"datagrams sent: {sent['genuine'] + n_hostile} ({sent['genuine']} genuine in "
          f"{args.scans} scans, {n_hostile} hostile)")
    for kind in KINDS:
        print(f"  hostile {kind:19s} {sent[kind]}")
    print(f"datagrams received by the source: {stats.datagrams}")
    print("counted, per drop reason (datagrams: foreign, corrupt, duplicate, late; "
          "scans: incomplete, outliers, overflow):")
    for name in ("foreign", "corrupt", "duplicate", "late", "incomplete", "outliers",
                 "overflow"):
        print(f"  {name:11s} {getattr(stats, name)}")
    print(f"  re-syncs    {stats.resyncs}")
    print(f"  NaN/inf points removed from delivered scans: {stats.nonfinite_points}")
    crashes = stats.errors + (0 if alive else 1)
    print(f"crashes: {crashes} (datagrams whose handling raised: {stats.errors}; receiver "
          f"thread {'alive' if alive else 'DEAD'})")
    delivered = [s.stamp_ns for s in got]
    genuine = set(genuine_stamps)
    n_genuine = sum(1 for s in delivered if s in genuine)
    print(f"genuine scans delivered: {n_genuine} of {args.scans} sent; other scans "
          f"delivered: {len(delivered) - n_genuine}")
    finite = all(np.isfinite(s.points).all() and np.isfinite(s.times).all() for s in got)
    vmap = VoxelMap(voxel=0.2, bounds=(np.full(3, -10.0), np.full(3, 10.0)))
    for s in got:
        clean, _ = filter_scan(s.points, s.times, 0.3, 10.0)
        vmap.integrate(np.zeros(3), clean.points, 10.0)
    origin, states = vmap.dense(np.full(3, -10.0), np.full(3, 10.0))
    map_ok = bool(np.isfinite(origin).all()) and states.size > 0
    print(f"no NaN/inf point delivered: {finite}; map from the delivered scans finite: "
          f"{map_ok} ({int(np.count_nonzero(states != UNKNOWN))} known voxels)")
    ok = crashes == 0 and finite and map_ok and n_genuine >= args.scans - 2
    print("OK" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
