"""MAVSDK (native binding, an independent client) flies `fp-emulator serve --flavor px4`:
discovery, telemetry, arm, takeoff to 2 m, offboard velocity, land; offboard loss ->
hold then land. The server runs as a subprocess at 2x so flights stay short.

MAVSDK-Python's own offboard example (set a setpoint, then ``offboard.start()`` at once)
runs unchanged in spirit against the emulator and, when one is found, against a real PX4
SITL (``FP_FLIGHT_PX4`` or ``../shared/px4``, found as tests/vehicle/test_link_px4_sitl.py
finds it; skipped with its one-line reason otherwise)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from ap_helpers import free_udp_ports

from tests.vehicle.test_link_px4_sitl import RUN, _free_instance, _why_not_runnable

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action, ActionError  # noqa: E402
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


def _serve(speedup: float) -> tuple[int, subprocess.Popen]:
    """``fp-emulator serve --flavor px4`` (one vehicle) on a free UDP port."""
    port = free_udp_ports(1)
    proc = subprocess.Popen(
        [sys.executable, "-m", "emulator.cli", "serve", "--flavor", "px4", "--vehicles", "1",
         "--base-port", str(port), "--speedup", str(speedup), "--duration", "240",
         "--status-interval", "0"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return port, proc


def _stop(proc: subprocess.Popen, sig: int = signal.SIGTERM) -> None:
    proc.send_signal(sig)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@pytest.fixture
def px4_server():
    port, proc = _serve(2.0)
    yield port, proc
    _stop(proc)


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

        # offboard after a short stream (the example test below starts at once)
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


@dataclass
class _ExampleFlight:
    """What MAVSDK's offboard velocity example saw (NED, m and m/s)."""

    modes: list               # flight modes sampled while flying the velocity
    moved_north_m: float      # north displacement over the velocity leg
    v_north_end_m_s: float    # north velocity at the end of the leg
    mode_after_stop: object   # flight mode after offboard.stop()


def _mavsdk_offboard_example(url: str, leg_s: float, boot_s: float) -> _ExampleFlight:
    """MAVSDK-Python's offboard_velocity_ned example flow (sync binding): connect, wait for
    health, arm, take off, ``set_velocity_ned(VelocityNedYaw(0, 0, 0, 0))`` then
    ``offboard.start()`` at once (no streaming first), 1 m/s north for ``leg_s`` wall
    seconds, ``offboard.stop()``, land. ``boot_s``: wall time allowed to become armable."""
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    try:
        assert sdk.add_any_connection(url) == mavsdk.ConnectionResult.SUCCESS
        system = sdk.first_autopilot(30.0)
        assert system is not None, f"MAVSDK did not discover a PX4 on {url}"
        tel, act, off = Telemetry(system), Action(system), Offboard(system)
        _wait(lambda: tel.health().is_global_position_ok and tel.health().is_home_position_ok
              and tel.health().is_armable, boot_s, "health ok")
        act.set_takeoff_altitude(2.0)
        for attempt in range(10):  # a real PX4 may still refuse for a moment after boot
            try:
                act.arm()
                break
            except ActionError:
                if attempt == 9:
                    raise
                time.sleep(1.0)
        _wait(tel.armed, 5, "armed")
        act.takeoff()
        _wait(lambda: tel.position().relative_altitude_m > 1.7, 30, "takeoff")
        _wait(lambda: tel.flight_mode() == FlightMode.HOLD, 15, "hold after takeoff")

        off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        off.start()  # raises OffboardError if the autopilot refuses the switch
        _wait(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 5, "offboard")
        n0 = tel.position_velocity_ned().position.north_m
        off.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
        modes, t_end = [], time.monotonic() + leg_s
        while time.monotonic() < t_end:
            modes.append(tel.flight_mode())
            time.sleep(0.05)
        pv = tel.position_velocity_ned()
        off.stop()
        _wait(lambda: tel.flight_mode() != FlightMode.OFFBOARD, 5, "offboard stopped")
        after = tel.flight_mode()
        act.land()
        _wait(lambda: tel.landed_state() == LandedState.ON_GROUND, 60, "landed")
        return _ExampleFlight(modes=modes, moved_north_m=pv.position.north_m - n0,
                              v_north_end_m_s=pv.velocity.north_m_s, mode_after_stop=after)
    finally:
        sdk.destroy()


@pytest.mark.timeout(120)
def test_mavsdk_offboard_example_starts_at_once_on_emulated_px4():
    """Issue 12: the example's setpoint-then-start is accepted, as by PX4 v1.14+."""
    port, proc = _serve(1.0)
    try:
        f = _mavsdk_offboard_example(f"udpin://0.0.0.0:{port}", leg_s=2.0, boot_s=10.0)
    finally:
        _stop(proc)
    assert set(f.modes) == {FlightMode.OFFBOARD}, f.modes
    assert f.moved_north_m > 1.2, f
    assert f.v_north_end_m_s == pytest.approx(1.0, abs=0.15)
    assert f.mode_after_stop == FlightMode.HOLD


@pytest.mark.skipif(_why_not_runnable() is not None, reason=str(_why_not_runnable()))
@pytest.mark.timeout(180)
def test_mavsdk_offboard_example_starts_at_once_on_real_px4(tmp_path: Path):
    """The same flow against PX4 SITL (SIH): its rules, not its (crude) timing."""
    n = _free_instance()
    px4 = subprocess.Popen([str(RUN), "-w", str(tmp_path / "px4"), "-i", str(n)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        f = _mavsdk_offboard_example(f"udpin://127.0.0.1:{14540 + n}", leg_s=2.0,
                                     boot_s=60.0)
    finally:
        _stop(px4)
    assert set(f.modes) == {FlightMode.OFFBOARD}, f.modes
    assert f.moved_north_m > 0.3, f  # SIH: 1 m/s is reached only after 4-6 s
    assert f.v_north_end_m_s > 0.3, f
    assert f.mode_after_stop == FlightMode.HOLD
