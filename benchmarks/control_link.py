"""Benchmark of the control room and the vehicle link (not a test).

    .venv/bin/python benchmarks/control_link.py [--repeats 5]

Prints medians (ms or us) of: a path on the 50 m x 50 m x 2 m sparse forest crop at 0.2 m
(search + shortcut; full resolution and coarsen=2), the blockage check of that path,
building a trajectory along it, sampling it, one limiter pass, and one VehicleLink.update()
+ send_setpoint() against the emulated PX4 autopilot in lockstep (the cost per control tick).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from fp_flight.control.limiter import Geofence, SetpointLimiter
from fp_flight.control.paths import DenseCrop, path_blocked, plan_path
from fp_flight.control.trajectory import Trajectory
from fp_flight.mission import LimitsConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.fixtures
from tests.fixtures.synthetic_forest import partial_forest  # noqa: E402


def median_ms(fn, repeats: int) -> tuple[float, object]:
    out, times = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times), out


def link_tick_us(seconds: float = 20.0) -> float | None:
    try:
        from emulator.autopilot.config import VehicleConfig
        from emulator.autopilot.vehicle import Vehicle
        from emulator.clock import SimClock
    except ImportError:
        return None
    from fp_flight.vehicle import LinkConfig, Phase, PipeTransport, VehicleLink

    clock = SimClock()
    home = (2.0, 2.0, 0.0)
    veh = Vehicle(VehicleConfig(flavor="px4", home_enu=home), clock)
    ours, theirs = PipeTransport.pair()
    link = VehicleLink(ours, clock, LinkConfig(start_enu=home))
    lim = SetpointLimiter(LimitsConfig(), Geofence(np.full(3, -10.0), np.full(3, 60.0)))
    traj = Trajectory.along([[2, 2, 1.5], [40, 2, 1.5]], 0, LimitsConfig())
    link.start()
    spent, ticks = 0.0, 0
    dt = 0.05
    for _ in range(int(seconds / dt)):
        clock.advance(int(dt * 1e9))
        data = theirs.recv()
        if data:
            veh.receive(data)
        veh.step(dt)
        theirs.send(veh.outgoing())
        t0 = time.perf_counter()
        link.update()
        if link.phase == Phase.READY:
            if ticks == 0:
                lim.reset(link.state.position, link.state.yaw_deg, clock.now_ns())
                traj = Trajectory.along([link.state.position, [40, 2, 1.5]], clock.now_ns(),
                                        LimitsConfig())
            link.send_setpoint(lim.apply(traj.sample(clock.now_ns())))
            ticks += 1
        spent += time.perf_counter() - t0
    return spent / max(int(seconds / dt), 1) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    f = partial_forest(size=50.0, height=2.0, voxel=0.2, density=0.1, seen_radius=100.0, seed=0)
    crop = DenseCrop(f.origin, f.states, f.voxel)
    start = np.array([1.0, 1.0, 1.5])
    goal = np.array([48.0, 47.0, 1.5])
    print(f"forest crop {f.states.shape} voxels, {len(f.trees)} trees")
    for c in (1, 2):
        ms, path = median_ms(lambda c=c: plan_path(crop, start, goal, 0.55, coarsen=c,
                                                   margin=2.0), args.repeats)
        n = 0 if path is None else len(path)
        length = 0.0 if path is None else float(np.linalg.norm(np.diff(path, axis=0),
                                                              axis=1).sum())
        print(f"plan_path coarsen={c}: {ms:8.1f} ms  ({n} waypoints, {length:.1f} m)")
    path = plan_path(crop, start, goal, 0.55, margin=2.0)
    ms, _ = median_ms(lambda: path_blocked(crop, path, 0.55), args.repeats)
    print(f"path_blocked:          {ms:8.1f} ms")
    ms, tr = median_ms(lambda: Trajectory.along(path, 0, LimitsConfig()), args.repeats)
    print(f"Trajectory.along:      {ms:8.2f} ms  (duration {tr.duration_s:.1f} s)")
    ts = np.arange(0, tr.end_ns, 50_000_000)
    ms, _ = median_ms(lambda: [tr.sample(int(t)) for t in ts], args.repeats)
    print(f"sample():              {ms / len(ts) * 1e3:8.1f} us per setpoint")
    lim = SetpointLimiter(LimitsConfig(), Geofence(np.full(3, -1.0), np.full(3, 51.0)))
    lim.reset(start, 0.0, 0)
    sps = [tr.sample(int(t)) for t in ts]
    ms, _ = median_ms(lambda: [lim.apply(s) for s in sps[1:200]], 1)
    print(f"SetpointLimiter.apply: {ms / 199 * 1e3:8.1f} us per setpoint")
    us = link_tick_us()
    if us is None:
        print("VehicleLink tick: emulator not importable, skipped")
    else:
        print(f"VehicleLink tick:      {us:8.1f} us (update + limit + send at 20 Hz, PX4)")


if __name__ == "__main__":
    main()
