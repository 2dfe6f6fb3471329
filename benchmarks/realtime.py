"""Real-time emulator benchmark: the cost of serving LiDARs and of truth coverage.

1. Per sweep (median of repeats, one core): LiDAR cast + UDP send by the
   :class:`~emulator.lidar_service.LidarService`, and the truth-side
   :class:`~emulator.observed_volume.ObservedVolume` marking the sweep's rays, for 4,000
   and 20,000-point sweeps in the paper's 50 m sparse forest.
2. The serve loop with N hovering vehicles each streaming a 20,000-point LiDAR at 10 Hz
   to a UDP port nobody reads (real sockets, 1x real time, 5 wall s): loop load
   (share of wall time spent working), overruns, worst lag. The loop's 50 Hz tick budget
   is the limit: load near 100 % means the vehicles no longer fit in one process.

Usage: .venv/bin/python benchmarks/realtime.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import threading
import time

import numpy as np

from emulator.autopilot import Vehicle
from emulator.autopilot.server import ServeOptions, Server
from emulator.clock import NS_PER_S, SimClock
from emulator.lidar_service import Home, LidarService, WorldSetup
from emulator.observed_volume import ObservedVolume
from emulator.ports import free_port_base
from emulator.sensors import LidarConfig
from emulator.world import make_world


def per_sweep(world, points: int, repeats: int) -> tuple[float, float]:
    """Median ms per sweep: (cast + send, truth marking)."""
    truth = world.ground_truth(0.2)
    start = Home(25.0, 25.0, 1.0)
    while world.collides(np.array([start.x, start.y, 1.0]), 1.0):
        start = Home(start.x + 0.5, start.y, 1.0)
    setup = WorldSetup(world, [start], LidarConfig(points=points, no_return=True),
                       scan_base_port=free_port_base(1))
    clock = SimClock()
    v = [Vehicle(c, clock) for c in setup.vehicle_configs("px4")]
    vol = ObservedVolume(truth, 10.0)
    rays: list[tuple[np.ndarray, np.ndarray]] = []
    service = LidarService(setup, v, clock, [lambda i, t, o, p: rays.append((o, p))])
    cast, mark = [], []
    for _ in range(repeats):
        clock.advance(NS_PER_S // 10)
        t0 = time.perf_counter()
        service(v, clock.now_ns())
        t1 = time.perf_counter()
        o, p = rays.pop()
        vol.add_rays(o, p)
        t2 = time.perf_counter()
        cast.append(t1 - t0)
        mark.append(t2 - t1)
    service.close()
    return statistics.median(cast) * 1e3, statistics.median(mark) * 1e3


def serve_load(world, n: int, seconds: float) -> tuple[float, int, float]:
    """(load, overruns, max lag ms) of a serve loop with n LiDAR vehicles at 1x."""
    xy = world.clear_starts(n, spacing=2.0, near=(5.0, 5.0))
    setup = WorldSetup(world, [Home(x, y, 1.0) for x, y, _, _ in xy],
                       LidarConfig(points=20_000, no_return=True),
                       scan_base_port=free_port_base(n))
    server = Server(ServeOptions(vehicles=n, base_port=free_port_base(n), status_interval=0,
                                 quiet=True, duration=seconds),
                    configs=setup.vehicle_configs("px4"))
    service = LidarService(setup, server.fleet.vehicles, server.clock)
    service.attach(server.fleet)
    t = threading.Thread(target=server.run)
    t.start()
    t.join()
    server.close()
    service.close()
    s = server.stats
    return s.load, s.overruns, s.max_lag_s * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    world = make_world("forest", density="sparse", size=(50.0, 50.0), seed=0)
    repeats = 10 if a.quick else 30
    print("per sweep (median ms, one core)      cast+send   truth marking")
    for pts in (4_000, 20_000):
        c, m = per_sweep(world, pts, repeats)
        print(f"  {pts:6d} points                     {c:8.1f}   {m:8.1f}")
    print("serve loop, N vehicles x 20k-point LiDAR at 10 Hz, 1x real time")
    print("   N   load   overruns   max lag ms")
    for n in ((1, 2) if a.quick else (1, 2, 4, 8)):
        load, over, lag = serve_load(world, n, 3.0 if a.quick else 5.0)
        print(f"  {n:2d}  {load * 100:4.0f}%   {over:8d}   {lag:9.0f}")


if __name__ == "__main__":
    main()
