"""Emulated-autopilot benchmark.

1. Lockstep speed (simulated seconds per wall second) with the in-process API: N vehicles
   flying OFFBOARD/GUIDED, a client encoding a velocity setpoint for every vehicle at 20 Hz
   and feeding it through ``receive()``, default telemetry drained with ``outgoing()`` (and,
   in the last column, also parsed by the client as a real link would).
2. Real time: one ``serve`` loop (50 Hz ticks, default telemetry, real UDP sockets) with N
   vehicles, each answered by a client process streaming 20 Hz setpoints; reports the
   loop's CPU load, achieved tick rate, overruns and worst lag.

Usage: .venv/bin/python benchmarks/emulator_autopilot.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import socket
import statistics
import threading
import time

from emulator.autopilot import Vehicle, VehicleConfig
from emulator.autopilot.mav import FrameSink, mavlink, new_mavlink
from emulator.autopilot.server import ServeOptions, Server
from emulator.clock import SimClock

M = mavlink
VEL_ONLY = 0b110111000111
DT = 0.05


class _Client:
    def __init__(self, v: Vehicle) -> None:
        self.v = v
        self.sink = FrameSink()
        self.mav = new_mavlink(self.sink, 255, 190)
        self.rx = new_mavlink(None, 255, 190)

    def send(self) -> None:
        for f in self.sink.drain():
            self.v.receive(f)


def _airborne_fleet(n: int, flavor: str) -> tuple[SimClock, list[_Client]]:
    clock = SimClock()
    cls = [_Client(Vehicle(VehicleConfig(flavor=flavor, system_id=i + 1,
                                         home_enu=(3.0 * i, 0.0, 0.0), epoch_unix_s=1.8e9),
                           clock)) for i in range(n)]

    def steps(k: int, setpoints: bool = False) -> None:
        for _ in range(k):
            for c in cls:
                if setpoints:
                    c.mav.set_position_target_local_ned_send(
                        0, c.v.config.system_id, 1, M.MAV_FRAME_LOCAL_NED, VEL_ONLY,
                        0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
                c.send()
            clock.advance(int(DT * 1e9))
            for c in cls:
                c.v.step(DT)
                c.v.outgoing()

    for c in cls:
        sid = c.v.config.system_id
        if flavor == "ardupilot":
            c.mav.command_long_send(sid, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
        c.mav.command_long_send(sid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        c.mav.command_long_send(sid, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, math.nan,
                                math.nan, math.nan, 3.0 if flavor == "ardupilot" else math.nan)
    steps(100, setpoints=flavor == "px4")
    if flavor == "px4":
        for c in cls:
            c.mav.command_long_send(c.v.config.system_id, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6,
                                    0, 0, 0, 0, 0)
        steps(2, setpoints=True)
    want = "OFFBOARD" if flavor == "px4" else "GUIDED"
    assert all(c.v.mode.name == want and c.v.armed and not c.v.landed for c in cls), \
        [(c.v.mode.name, c.v.armed) for c in cls]
    return clock, cls


def lockstep_speed(n: int, flavor: str, sim_s: float, parse: bool) -> tuple[float, float]:
    """Simulated seconds per wall second and per CPU second (the latter is immune to other
    processes sharing the cores), setpoints at 20 Hz for every vehicle."""
    clock, cls = _airborne_fleet(n, flavor)
    k = int(sim_s / DT)
    t0, c0 = time.perf_counter(), time.process_time()
    for j in range(k):
        vx = math.sin(j * 0.01)
        for c in cls:
            c.mav.set_position_target_local_ned_send(
                0, c.v.config.system_id, 1, M.MAV_FRAME_LOCAL_NED, VEL_ONLY,
                0, 0, 0, vx, 0.5, 0, 0, 0, 0, 0, 0)
            c.send()
        clock.advance(int(DT * 1e9))
        for c in cls:
            c.v.step(DT)
            out = c.v.outgoing()
            if parse:
                c.rx.parse_buffer(out)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    assert all(c.v.mode.name in ("OFFBOARD", "GUIDED") for c in cls)
    return sim_s / wall, sim_s / cpu


def _client_proc(base: int, n: int, seconds: float, ready) -> None:
    """Binds base+i, learns each vehicle's address, streams 20 Hz setpoints back."""
    socks = []
    for i in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", base + i))
        s.setblocking(False)
        socks.append(s)
    ready.set()
    sink = FrameSink()
    mav = new_mavlink(sink, 255, 190)
    addr: list = [None] * n
    t_end = time.monotonic() + seconds
    nxt = time.monotonic()
    while time.monotonic() < t_end:
        for i, s in enumerate(socks):
            try:
                while True:
                    _, a = s.recvfrom(65535)
                    addr[i] = a
            except BlockingIOError:
                pass
        if time.monotonic() >= nxt:
            nxt += 0.05
            for i, s in enumerate(socks):
                if addr[i] is not None:
                    mav.set_position_target_local_ned_send(
                        0, i + 1, 1, M.MAV_FRAME_LOCAL_NED, VEL_ONLY, 0, 0, 0, 0, 0, 0,
                        0, 0, 0, 0, 0)
                    s.sendto(b"".join(sink.drain()), addr[i])
        time.sleep(0.002)


def realtime(n: int, seconds: float) -> dict[str, float]:
    base = 30000 + (hash((n, time.time())) % 20000)
    ready = mp.Event()
    proc = mp.Process(target=_client_proc, args=(base, n, seconds + 1.0, ready), daemon=True)
    proc.start()
    ready.wait(10)
    srv = Server(ServeOptions(vehicles=n, flavor="px4", base_port=base, quiet=True,
                              duration=seconds))
    th = threading.Thread(target=srv.run)
    th.start()
    th.join()
    srv.close()
    proc.join(5)
    s = srv.stats
    rx = sum(v.counters.setpoints for v in srv.fleet.vehicles)
    return {"load": s.load, "tick_hz": s.ticks / s.wall_s, "overruns": s.overruns,
            "max_lag_ms": s.max_lag_s * 1000, "setpoints_per_s": rx / seconds}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--only", choices=["lockstep", "realtime"], default=None)
    args = ap.parse_args()
    sim_s = 30.0 if args.quick else 120.0
    rt_s = 4.0 if args.quick else 10.0
    reps = 1 if args.quick else 3

    if args.only != "realtime":
        _lockstep_table(sim_s, reps)
    if args.only != "lockstep":
        _realtime_table(rt_s)


def _lockstep_table(sim_s: float, reps: int) -> None:
    print(f"Lockstep ({sim_s:.0f} simulated s, dt {DT} s, 20 Hz setpoints per vehicle, "
          f"default telemetry; median of {reps})")
    print(f"{'flavor':<10}{'vehicles':>9}{'sim s / wall s':>16}{'sim s / CPU s':>15}"
          f"{'+ client parse (CPU)':>22}")
    for flavor in ("px4", "ardupilot"):
        for n in (1, 4, 10):
            runs = [lockstep_speed(n, flavor, sim_s, False) for _ in range(reps)]
            wall = statistics.median(r[0] for r in runs)
            cpu = statistics.median(r[1] for r in runs)
            parsed = statistics.median(lockstep_speed(n, flavor, sim_s, True)[1]
                                       for _ in range(reps))
            print(f"{flavor:<10}{n:>9}{wall:>15.0f}x{cpu:>14.0f}x{parsed:>21.0f}x")
    print(f"(load average while running: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")


def _realtime_table(rt_s: float) -> None:
    print(f"\nReal time at 1x (px4, UDP, 50 Hz loop, {rt_s:.0f} s each, client streams 20 Hz "
          "setpoints per vehicle)")
    print(f"{'vehicles':>9}{'loop load':>11}{'tick Hz':>9}{'overruns':>10}{'max lag ms':>12}"
          f"{'setpoints/s':>13}")
    for n in (1, 10, 20, 40, 80, 160):
        r = realtime(n, rt_s)
        print(f"{n:>9}{r['load'] * 100:>10.0f}%{r['tick_hz']:>9.1f}{r['overruns']:>10.0f}"
              f"{r['max_lag_ms']:>12.1f}{r['setpoints_per_s']:>13.0f}")


if __name__ == "__main__":
    main()
