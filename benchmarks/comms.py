"""Benchmark: team-link message costs, map-delta traffic of a real flight, relay and
end-to-end throughput.

    .venv/bin/python benchmarks/comms.py [--seconds 30] [--density sparse] [--only NAME]

Sections (medians; the machine is shared):

- ``messages``: per message, sealing (header + HMAC-SHA256/16) and opening a status-sized
  and a full 1400-byte datagram; status, target and 300-viewpoint payload codecs.
- ``flight``: one drone flies ``--seconds`` at 1 m/s (10 Hz Mid-360-like scans by Open3D
  ray casting in the 50 m forest, free space carved to 10 m) into a 0.2 m VoxelMap; every
  0.5, 1, 2 and 5 s (the link's ``delta_period_s``, default 1 s) the delta since the
  previous cut is compressed as the link would send it. Reports the delta bytes per
  second of flight per peer and layer (with datagram overhead), the blocks per cut, and
  the size of a catch-up from scratch at the end.
- ``relay``: datagrams per second through ``RadioRelay.step`` (3 drones, 1400-byte
  datagrams, all in range).
- ``link``: two TeamComms on 127.0.0.1 with an unlimited budget: time to send, receive,
  verify and merge the flight's whole map (MB/s of compressed delta, blocks/s merged),
  and the cost of an idle ``poll`` (the per-tick overhead when nothing is due).
"""

from __future__ import annotations

import argparse
import socket
import statistics
import time
from collections.abc import Callable

import numpy as np

from emulator.radio import RadioModel, RadioRelay
from emulator.sensors import Lidar, LidarConfig, pose_matrix
from emulator.world import make_forest
from fp_flight.clock import ManualClock
from fp_flight.comms import CommsConfig, PeerStatus, TeamComms
from fp_flight.comms.payloads import (
    CHUNK_HEAD,
    PeerTarget,
    decode_status,
    decode_target,
    decode_viewpoints,
    encode_status,
    encode_target,
    encode_viewpoints,
)
from fp_flight.comms.wire import OVERHEAD, MsgType, open_datagram, seal
from fp_flight.fp.merge import ViewpointSet
from fp_flight.perception.voxel_map import VoxelMap

KEY = b"benchmark-team-key"


def _us(fn: Callable[[], object], n: int = 2000) -> float:
    """Median microseconds per call, over batches of 50 calls."""
    batches = []
    for _ in range(max(1, n // 50)):
        t = time.perf_counter()
        for _ in range(50):
            fn()
        batches.append((time.perf_counter() - t) / 50)
    return 1e6 * statistics.median(batches)


def bench_messages() -> None:
    status = PeerStatus(position=np.array([1.0, 2.0, 1.5]), velocity=np.array([0.5, 0.0, 0.0]),
                        yaw_deg=30.0, phase="ready", target=np.array([5.0, 5.0, 1.5]),
                        map_version=1234, exploring_done=False,
                        acks={1: 100, 2: 200, 3: 300})
    sp = encode_status(status)
    chunk = bytes(1400 - OVERHEAD)
    rng = np.random.default_rng(0)
    vs = ViewpointSet(rng.uniform(0, 50, (300, 3)), rng.uniform(-3, 3, 300),
                      rng.uniform(0, 100, 300), np.zeros(300, int))
    vp = encode_viewpoints(vs)
    tp = encode_target(PeerTarget(np.array([1.0, 2.0, 3.0]), 10.0))
    ds = seal(KEY, MsgType.STATUS, 0, 1, 0, sp)
    dc = seal(KEY, MsgType.CHUNK, 0, 1, 0, chunk)
    print(f"messages (median us per message; status payload {len(sp)} B, datagram "
          f"{len(ds)} B; 300 viewpoints {len(vp)} B)")
    rows = [
        ("seal status datagram", lambda: seal(KEY, MsgType.STATUS, 0, 1, 0, sp)),
        ("open status datagram", lambda: open_datagram(KEY, ds)),
        ("seal 1400 B datagram", lambda: seal(KEY, MsgType.CHUNK, 0, 1, 0, chunk)),
        ("open 1400 B datagram", lambda: open_datagram(KEY, dc)),
        ("encode status", lambda: encode_status(status)),
        ("decode status", lambda: decode_status(sp)),
        ("encode target", lambda: encode_target(PeerTarget(np.zeros(3), 0.0))),
        ("decode target", lambda: decode_target(tp)),
        ("encode 300 viewpoints", lambda: encode_viewpoints(vs)),
        ("decode 300 viewpoints", lambda: decode_viewpoints(vp)),
    ]
    for name, fn in rows:
        print(f"  {name:24s} {_us(fn):8.1f} us")


PERIODS = (0.5, 1.0, 2.0, 5.0)


def _flight_map(seconds: float, density: str
                ) -> tuple[VoxelMap, dict[float, list[tuple[int, int, int]]]]:
    """Fly, cutting deltas every period of ``PERIODS``; returns the map and per period
    and cut (blocks, delta bytes, datagram bytes)."""
    world = make_forest(density, seed=0)
    lidar = Lidar(LidarConfig(no_return=True, fov_v=(-52.0, 7.0)), world.scene)
    m = VoxelMap(0.2, source_id=0)
    cuts: dict[float, list[tuple[int, int, int]]] = {p: [] for p in PERIODS}
    version = dict.fromkeys(PERIODS, 0)
    chunk_data = 1400 - OVERHEAD - CHUNK_HEAD.size
    x, n = 3.0, int(seconds * 10)
    t0 = time.perf_counter()
    for k in range(n):
        while world.collides(np.array([x, 25.0, 1.5]), 0.5):
            x += 0.1
        pose = pose_matrix(x, 25.0 + 3.0 * np.sin(k / 40), 1.5, yaw=0.02 * k)
        pts, _ = lidar.scan(pose)
        world_pts = pts.astype(np.float64) @ pose[:3, :3].T + pose[:3, 3]
        m.integrate(pose[:3, 3], world_pts, 10.0)
        x += 0.1
        for period in PERIODS:
            every = round(period * 10)
            if k % every == every - 1:
                delta = m.delta_since(version[period])
                version[period] = delta.sender_version
                parts = _parts(delta, 64)
                wire = sum(len(p) + -(-len(p) // chunk_data) * (OVERHEAD + CHUNK_HEAD.size)
                           for p in parts)
                cuts[period].append((delta.n_blocks, sum(len(p) for p in parts), wire))
    print(f"  flew {n} scans in {time.perf_counter() - t0:.1f} s wall")
    return m, cuts


def _parts(delta, blocks_per_part: int) -> list[bytes]:
    """The compressed parts the link would send for ``delta`` (same split as TeamComms)."""
    from fp_flight.perception.map_delta import DeltaLayer, MapDelta

    b = blocks_per_part
    out = []
    for la in delta.layers:
        for s in range(0, la.coords.shape[0], b):
            piece = DeltaLayer(la.source, la.coords[s:s + b], la.versions[s:s + b],
                               la.values[s:s + b])
            out.append(MapDelta(delta.voxel, delta.sender, delta.sender_version, [piece])
                       .to_bytes())
    return out or [MapDelta(delta.voxel, delta.sender, delta.sender_version).to_bytes()]


def bench_flight(seconds: float, density: str) -> VoxelMap:
    print(f"flight ({seconds:.0f} s at 1 m/s, 50 m {density} forest, 0.2 m voxels)")
    m, cuts = _flight_map(seconds, density)
    for period, rows in cuts.items():
        blocks = np.array([c[0] for c in rows])
        delta_b = np.array([c[1] for c in rows])
        per_s = np.array([c[2] for c in rows]) / period
        per_block = np.median(delta_b / np.maximum(blocks, 1))
        print(f"  cut every {period:3.1f} s: median {np.median(blocks):5.0f} blocks, "
              f"{np.median(delta_b) / 1e3:6.1f} kB ({per_block:.0f} B/block); per peer median "
              f"{np.median(per_s) / 1e3:5.1f} kB/s, "
              f"mean {per_s.mean() / 1e3:5.1f} kB/s, max {per_s.max() / 1e3:5.1f} kB/s")
    full = _parts(m.delta_since(0), 64)
    print(f"  catch-up from scratch after {seconds:.0f} s: {m.n_blocks} blocks, "
          f"{sum(len(p) for p in full) / 1e3:.0f} kB in {len(full)} parts")
    return m


def bench_relay() -> None:
    socks = []
    for _ in range(3):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        socks.append(s)
    relay = RadioRelay({i: s.getsockname() for i, s in enumerate(socks)},
                       RadioModel(range_m=30.0, latency_s=0.0, bandwidth=None))
    pos = np.array([[0.0, 0, 0], [5.0, 0, 0], [10.0, 0, 0]])
    data = bytes(1400)
    total, spent = 0, 0.0
    for rnd in range(20):
        for i, s in enumerate(socks):
            for j in range(3):
                if j != i:
                    for _ in range(100):
                        s.sendto(data, relay.address_for(j))
        t = time.perf_counter()
        total += relay.step(rnd, pos)
        spent += time.perf_counter() - t
        for s in socks:
            while True:
                try:
                    s.recvfrom(65536)
                except BlockingIOError:
                    break
    relay.close()
    for s in socks:
        s.close()
    print(f"relay: {total} datagrams of 1400 B forwarded, {total / spent:,.0f} datagrams/s "
          f"({total * 1400 / spent / 1e6:.1f} MB/s) in step (recv + model + send)")


def bench_link(m: VoxelMap) -> None:
    clock = ManualClock()
    cfg = CommsConfig(max_age_s=None)
    t = time.perf_counter()
    a = TeamComms(0, KEY, ("127.0.0.1", 0), [], clock, 1e12, m, cfg)
    b = TeamComms(1, KEY, ("127.0.0.1", 0), [a.address], clock, 1e12,
                  VoxelMap(m.voxel, source_id=1), cfg)
    a.add_peer(b.address)
    for c in (a, b):
        c.set_status(PeerStatus(np.zeros(3)))
    for _ in range(5000):
        clock.advance(1_000_000)
        b.poll()
        a.poll()
        if b.peers.get(0) is not None and b.peers[0].have >= m.version:
            break
    dt = time.perf_counter() - t
    rx = sum(s.bytes_rx for s in b.stats())
    done = b.peers[0].have >= m.version
    idle = _us(lambda: a.poll(), 1000)
    print(f"link: idle poll (nothing to receive or send) {idle:.1f} us")
    print(f"link: whole map {m.n_blocks} blocks, {rx / 1e6:.2f} MB on the wire, "
          f"{'merged' if done else 'NOT complete'} in {dt * 1e3:.0f} ms from the first "
          f"status: {rx / dt / 1e6:.1f} MB/s, {m.n_blocks / dt:,.0f} blocks/s (cut, "
          f"compress, seal, send, verify, reassemble, merge)")
    a.close()
    b.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--density", default="sparse")
    ap.add_argument("--only", choices=["messages", "flight", "relay", "link"])
    args = ap.parse_args()
    if args.only in (None, "messages"):
        bench_messages()
    m = None
    if args.only in (None, "flight", "link"):
        m = bench_flight(args.seconds, args.density)
    if args.only in (None, "relay"):
        bench_relay()
    if m is not None and args.only in (None, "link"):
        bench_link(m)


if __name__ == "__main__":
    main()
