"""MAVSDK against `fp-emulator serve --flavor ardupilot` over TCP (as against ArduPilot
SITL): discovery as ArduPilot, arm in STABILIZE, takeoff (MAVSDK switches to GUIDED), land."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from ap_helpers import free_tcp_ports

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]


def _wait(cond, timeout: float, what: str) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.mark.timeout(90)
def test_mavsdk_flies_ardupilot_over_tcp():
    port = free_tcp_ports(1)
    proc = subprocess.Popen(
        [sys.executable, "-m", "emulator.cli", "serve", "--flavor", "ardupilot",
         "--base-port", str(port), "--speedup", "2", "--duration", "120",
         "--status-interval", "0"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    try:
        deadline = time.monotonic() + 10
        while True:  # the server needs a moment to listen
            if sdk.add_any_connection(f"tcpout://127.0.0.1:{port}") == \
                    mavsdk.ConnectionResult.SUCCESS:
                break
            assert time.monotonic() < deadline, "cannot connect"
            time.sleep(0.2)
        system = sdk.first_autopilot(15.0)
        assert system is not None
        assert system.autopilot_type() == mavsdk.Autopilot.ARDUPILOT
        tel, act = Telemetry(system), Action(system)
        _wait(lambda: tel.health().is_armable and tel.health().is_home_position_ok, 10,
              "armable")
        assert tel.flight_mode() == FlightMode.STABILIZED
        act.set_takeoff_altitude(3.0)
        act.arm()
        act.takeoff()
        _wait(lambda: tel.position().relative_altitude_m > 2.9, 15, "3 m")
        assert tel.flight_mode() == FlightMode.OFFBOARD  # MAVSDK reports GUIDED as offboard
        act.land()
        _wait(lambda: tel.landed_state() == LandedState.ON_GROUND, 20, "landed")
        _wait(lambda: not tel.armed(), 10, "disarmed after landing")
        assert tel.flight_mode() == FlightMode.LAND
    finally:
        sdk.destroy()
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
