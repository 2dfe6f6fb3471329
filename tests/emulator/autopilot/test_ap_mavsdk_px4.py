"""MAVSDK (native binding, an independent client) flies `fp-emulator serve --flavor px4`:
discovery, telemetry, arm, takeoff to 2 m, offboard velocity, land; offboard loss ->
hold then land. The server runs as a subprocess at 2x so flights stay short."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from ap_helpers import free_udp_ports

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import Offboard, OffboardError, VelocityNedYaw  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]


def _wait(cond, timeout: float, what: str) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _start_offboard(off: Offboard) -> None:
    """Like a real client: retry while the autopilot says the stream is not there yet."""
    for attempt in range(5):
        try:
            off.start()
            return
        except OffboardError:
            if attempt == 4:
                raise
            time.sleep(0.5)


@pytest.fixture
def px4_server():
    port = free_udp_ports(1)
    proc = subprocess.Popen(
        [sys.executable, "-m", "emulator.cli", "serve", "--flavor", "px4", "--vehicles", "1",
         "--base-port", str(port), "--speedup", "2", "--duration", "240",
         "--status-interval", "0"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    yield port, proc
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()


@pytest.mark.timeout(150)
def test_mavsdk_flies_px4_and_offboard_loss_fails_safe(px4_server):
    port, proc = px4_server
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    try:
        assert sdk.add_any_connection(f"udpin://0.0.0.0:{port}") == \
            mavsdk.ConnectionResult.SUCCESS
        system = sdk.first_autopilot(15.0)
        assert system is not None, "MAVSDK did not discover the emulated PX4"
        assert system.get_system_id() == 1
        assert system.autopilot_type() == mavsdk.Autopilot.PX4
        tel, act, off, param = Telemetry(system), Action(system), Offboard(system), Param(system)

        _wait(lambda: tel.health().is_global_position_ok and tel.health().is_home_position_ok
              and tel.health().is_armable, 10, "health ok")
        pos, bat = tel.position(), tel.battery()
        assert pos.latitude_deg == pytest.approx(47.397742, abs=1e-5)
        assert pos.longitude_deg == pytest.approx(8.545594, abs=1e-5)
        assert pos.relative_altitude_m == pytest.approx(0.0, abs=0.05)
        assert 15.0 < bat.voltage_v < 17.0 and bat.remaining_percent > 95

        # tolerate a loaded CI machine: 2 s of emulator time (1 s wall) without setpoints
        param.set_param_float("COM_OF_LOSS_T", 2.0)
        act.set_takeoff_altitude(2.0)
        assert act.get_takeoff_altitude() == pytest.approx(2.0)
        act.arm()
        _wait(tel.armed, 5, "armed")
        act.takeoff()
        _wait(lambda: tel.position().relative_altitude_m > 1.9, 15, "2 m altitude")
        _wait(lambda: tel.flight_mode() == FlightMode.HOLD, 5, "hold after takeoff")
        assert tel.position().relative_altitude_m == pytest.approx(2.0, abs=0.15)

        # offboard: setpoints must stream ~1 s before the switch is allowed
        off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        time.sleep(0.8)  # 1.6 s of emulator time at 2x
        _start_offboard(off)
        _wait(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 5, "offboard")
        n0 = tel.position_velocity_ned().position.north_m
        off.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
        _wait(lambda: tel.position_velocity_ned().position.north_m > n0 + 2.0, 10,
              "moving north")
        v = tel.position_velocity_ned().velocity
        assert v.north_m_s == pytest.approx(1.0, abs=0.15)
        assert abs(v.east_m_s) < 0.1
        act.land()
        _wait(lambda: tel.landed_state() == LandedState.ON_GROUND, 20, "landed")
        _wait(lambda: not tel.armed(), 10, "auto-disarm after landing")

        # second flight: offboard loss -> hold for COM_FAIL_ACT_T, then land
        param.set_param_float("COM_FAIL_ACT_T", 2.0)
        assert param.get_param_float("COM_FAIL_ACT_T") == pytest.approx(2.0)
        act.arm()
        act.takeoff()
        _wait(lambda: tel.position().relative_altitude_m > 1.9, 15, "2 m again")
        off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        time.sleep(0.8)
        _start_offboard(off)
        _wait(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 5, "offboard again")
        off.destroy()  # MAVSDK stops streaming setpoints: the link to the offboard computer is lost
        _wait(lambda: tel.flight_mode() == FlightMode.HOLD, 5, "failsafe hold")
        assert tel.position().relative_altitude_m > 1.5
        _wait(lambda: tel.flight_mode() == FlightMode.LAND, 5, "failsafe land")
        _wait(lambda: tel.landed_state() == LandedState.ON_GROUND, 20, "landed by failsafe")
    finally:
        sdk.destroy()
    assert proc.poll() is None, "server exited early"
