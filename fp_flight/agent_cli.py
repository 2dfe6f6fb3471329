"""``fp-flight fly``: the onboard agent alone, as deployed on a companion computer.

Connects to one autopilot (PX4 or ArduPilot, detected from its heartbeat), reads scans
from a scan source, explores with the mission's planner, and lands when nothing reachable
is left to explore, when the mission's time limit passes, or on Ctrl-C / SIGTERM. The
control loop runs at the mission's setpoint rate on the wall clock; planning runs on a
worker thread beside it.
"""

from __future__ import annotations

import argparse
import signal
import time
from pathlib import Path

from fp_flight.clock import MonotonicClock
from fp_flight.comms import comms_for_mission
from fp_flight.errors import BadInput
from fp_flight.mission import load_mission
from fp_flight.perception.scan_source import open_scan_source
from fp_flight.vehicle import open_transport
from fp_flight.wiring import build_agent, open_log

COMMS_PORT_BASE = 7600
"""Drone I listens for its peers on UDP 7600+I unless ``--listen`` says otherwise."""


def _hostport(text: str, flag: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise BadInput(f"{flag} {text!r}: expected host:port, e.g. 192.168.1.12:7601")
    return (host or "0.0.0.0", int(port))


def fly(args: argparse.Namespace) -> int:
    """Run the agent until done; exit 0 when it explored everything reachable, else 1."""
    mission = load_mission(args.mission, args.overrides)
    if not 0 <= args.id < mission.team.count:
        raise BadInput(f"--id {args.id}: the mission has drones 0..{mission.team.count - 1}")
    listen = _hostport(args.listen or f"0.0.0.0:{COMMS_PORT_BASE + args.id}", "--listen")
    peers = [_hostport(p, "--peers") for p in args.peers]
    clock = MonotonicClock()
    transport = open_transport(args.connect)
    scans = open_scan_source(args.lidar)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = open_log(out / f"{mission.name}-uav{args.id}.mcap", mission, "fly",
                   Path(args.mission).read_text(encoding="utf-8"), drone=args.id,
                   connect=args.connect, overrides=" ".join(args.overrides))
    agent = build_agent(mission, args.id, transport, scans, clock, log, background=True)
    if args.peers:
        try:
            comms = comms_for_mission(mission, args.id, listen, peers, clock, agent.map)
        except OSError as err:
            raise BadInput(f"--listen {listen[0]}:{listen[1]}: {err.strerror}") from None
        agent.attach_comms(comms)

    stop = {"now": False}

    def _stop(*_: object) -> None:
        stop["now"] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    period = 1.0 / mission.limits.setpoint_rate
    limit_ns = int(mission.success.time_limit * 1e9)
    finishing = False
    next_tick = time.monotonic()
    try:
        while True:
            agent.step()
            phase = agent.link.state.phase
            if not finishing and (stop["now"] or agent.status.exploring_done
                                  or clock.now_ns() > limit_ns):
                agent.finish()
                finishing = True
            if finishing and phase in ("DONE", "PILOT"):
                break
            next_tick += period
            time.sleep(max(0.0, next_tick - time.monotonic()))
    finally:
        agent.close()
        scans.close()
        transport.close()
        log.close()
    return 0 if agent.status.exploring_done else 1
