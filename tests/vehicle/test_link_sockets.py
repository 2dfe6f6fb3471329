"""VehicleLink against ``fp-emulator serve`` in a separate process over real sockets."""

import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from emulator.clock import ScaledWallClock
from fp_flight.control.limiter import Geofence, SetpointLimiter
from fp_flight.control.trajectory import Trajectory
from fp_flight.mission import LimitsConfig
from fp_flight.vehicle import LinkConfig, Phase, VehicleLink, open_transport

SPEEDUP = 3.0
LIMITS = LimitsConfig()


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def serve(flavor: str, port: int, log) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "emulator.cli", "serve", "--flavor", flavor, "--vehicles", "1",
         "--base-port", str(port), "--speedup", str(SPEEDUP), "--duration", "120",
         "--quiet"],
        stdout=log, stderr=subprocess.STDOUT)


def fly_mission(link: VehicleLink, clock, goal: np.ndarray, wall_timeout: float) -> list[str]:
    """Take off, fly a limited trajectory to ``goal``, land; returns the phases seen."""
    phases: list[str] = []
    lim = SetpointLimiter(LIMITS, Geofence(np.full(3, -20.0), np.full(3, 20.0)))
    traj = None
    last_sp = 0
    link.start()
    end = time.monotonic() + wall_timeout
    while time.monotonic() < end and link.phase != Phase.DONE:
        link.update()
        now = clock.now_ns()
        if not phases or phases[-1] != link.phase:
            phases.append(str(link.phase))
        if link.phase == Phase.READY:
            if traj is None:
                lim.reset(link.state.position, link.state.yaw_deg, now)
                traj = Trajectory.along(np.vstack([link.state.position, goal]), now, LIMITS)
            if now - last_sp >= 50_000_000:
                last_sp = now
                link.send_setpoint(lim.apply(traj.sample(now)))
            if traj.done(now) and np.linalg.norm(link.state.position - goal) < 0.2:
                link.finish()
        time.sleep(0.002)
    return phases


@pytest.mark.timeout(90)
def test_px4_over_udp(tmp_path):
    clock = ScaledWallClock(SPEEDUP)
    transport = open_transport("udpin://127.0.0.1:0", clock)
    log = open(tmp_path / "serve.log", "w")  # noqa: SIM115 - closed with the process
    proc = serve("px4", transport.local_port, log)
    try:
        link = VehicleLink(transport, clock, LinkConfig(start_enu=(0.0, 0.0, 0.0)))
        phases = fly_mission(link, clock, np.array([2.0, 1.0, 1.5]), 45.0)
        assert phases[-1] == "DONE", (phases, list(link.events),
                                      (tmp_path / "serve.log").read_text()[-2000:])
        assert {"PREFLIGHT", "TAKEOFF", "READY", "LANDING"} <= set(phases)
        assert link.state.flavor == "px4" and not link.state.armed
        assert link.stats.bad_messages == 0
    finally:
        proc.kill()
        proc.wait()
        log.close()
        transport.close()


@pytest.mark.timeout(90)
def test_ardupilot_over_tcp(tmp_path):
    clock = ScaledWallClock(SPEEDUP)
    port = free_tcp_port()
    log = open(tmp_path / "serve.log", "w")  # noqa: SIM115 - closed with the process
    proc = serve("ardupilot", port, log)
    transport = open_transport(f"tcp://127.0.0.1:{port}", clock)  # reconnects until up
    try:
        link = VehicleLink(transport, clock, LinkConfig(start_enu=(5.0, 5.0, 0.0)))
        phases = fly_mission(link, clock, np.array([6.0, 7.0, 1.5]), 45.0)
        assert phases[-1] == "DONE", (phases, list(link.events),
                                      (tmp_path / "serve.log").read_text()[-2000:])
        assert link.state.flavor == "ardupilot" and not link.state.armed
        assert np.linalg.norm(link.state.position[:2] - [6.0, 7.0]) < 0.3  # landed there
    finally:
        proc.kill()
        proc.wait()
        log.close()
        transport.close()
