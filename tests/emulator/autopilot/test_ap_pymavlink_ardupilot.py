"""pymavlink over TCP (its default ArduPilot connection string) against the ArduCopter
flavour served at 4x: GUIDED, arm, takeoff, velocity and position targets, GUID_TIMEOUT,
LAND. Timeouts run on the emulator clock, so 4x changes nothing but wall time."""

from __future__ import annotations

import threading
import time

import pytest
from ap_helpers import POS_ONLY, VEL_ONLY, free_tcp_ports

from emulator.autopilot.mav import mavlink as M
from emulator.autopilot.server import ServeOptions, Server

mavutil = pytest.importorskip("pymavlink.mavutil")
SPEEDUP = 4.0


@pytest.fixture
def ardu_server():
    base = free_tcp_ports(1)
    srv = Server(ServeOptions(vehicles=1, flavor="ardupilot", base_port=base, speedup=SPEEDUP,
                              quiet=True))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    yield base, srv
    srv.stop()
    th.join(5)
    srv.close()


class Client:
    def __init__(self, port: int) -> None:
        self.c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255,
                                            source_component=190)
        self.c.wait_heartbeat(timeout=10)
        self.last: dict[str, object] = {}

    def pump(self, seconds: float = 0.0) -> None:
        t_end = time.monotonic() + seconds
        while True:
            m = self.c.recv_match(blocking=True, timeout=0.02)
            if m is not None:
                self.last[m.get_type()] = m
            if time.monotonic() >= t_end and m is None:
                return

    def ack(self, command: int, timeout: float = 5.0) -> int:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            m = self.c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
            if m is not None and m.command == command:
                return m.result
        raise AssertionError(f"no COMMAND_ACK for {command}")

    def command(self, command: int, *p: float) -> int:
        p = list(p) + [0.0] * (7 - len(p))
        self.c.mav.command_long_send(self.c.target_system, 1, command, 0, *p)
        return self.ack(command)

    def wait(self, cond, timeout: float, what: str) -> None:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            self.pump()
            if cond():
                return
        raise AssertionError(f"timed out waiting for {what}")

    def lpos(self):
        return self.last.get("LOCAL_POSITION_NED")

    def setpoint(self, mask: int, pos=(0, 0, 0), vel=(0, 0, 0)) -> None:
        self.c.mav.set_position_target_local_ned_send(
            0, self.c.target_system, 1, M.MAV_FRAME_LOCAL_NED, mask, *pos, *vel,
            0, 0, 0, 0, 0)


@pytest.mark.timeout(120)
def test_pymavlink_guided_flight_over_tcp(ardu_server):
    base, srv = ardu_server
    cl = Client(base)
    hb = cl.c.messages["HEARTBEAT"]
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == M.MAV_TYPE_QUADROTOR
    assert cl.c.flightmode == "STABILIZE"
    v = srv.fleet.vehicles[0]

    # LAND is not an armable mode; takeoff is refused outside GUIDED
    cl.c.set_mode("LAND")
    assert cl.ack(M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
    assert cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
    assert cl.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == M.MAV_RESULT_FAILED

    cl.c.mav.param_set_send(cl.c.target_system, 1, b"GUID_TIMEOUT", 2.0,
                            M.MAV_PARAM_TYPE_REAL32)
    pv = cl.c.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
    assert pv.param_id == "GUID_TIMEOUT" and pv.param_value == pytest.approx(2.0)

    cl.c.set_mode("GUIDED")  # pymavlink sends MAV_CMD_DO_SET_MODE with the ArduCopter number
    assert cl.ack(M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
    assert cl.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == M.MAV_RESULT_FAILED
    assert cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    cl.wait(lambda: cl.c.motors_armed(), 5, "armed")
    # targets are ignored on the ground until the takeoff
    cl.setpoint(VEL_ONLY, vel=(1.0, 0, 0))
    assert cl.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == M.MAV_RESULT_ACCEPTED
    cl.wait(lambda: cl.lpos() is not None and cl.lpos().z < -2.9, 10, "3 m altitude")
    assert abs(cl.lpos().x) < 0.05
    assert v.counters.setpoints_ignored >= 1

    # velocity target: moves north, then GUID_TIMEOUT (2 s emulator time) stops it
    t_end = time.monotonic() + 2.0
    while time.monotonic() < t_end:
        cl.setpoint(VEL_ONLY, vel=(2.0, 0, 0))
        cl.pump(0.05)
    assert cl.lpos().vx == pytest.approx(2.0, abs=0.2)
    tgt = cl.last["POSITION_TARGET_LOCAL_NED"]
    assert tgt.type_mask == VEL_ONLY and tgt.vx == pytest.approx(2.0)
    cl.wait(lambda: abs(cl.lpos().vx) < 0.05, 5, "GUID_TIMEOUT stop")
    timeouts = v.counters.guided_timeouts
    assert timeouts >= 1  # (more only if this loaded machine stalled the client > 0.5 s)
    x_stop = cl.lpos().x
    cl.pump(0.5)
    assert cl.lpos().x == pytest.approx(x_stop, abs=0.05)

    # position target: goes there and holds well past GUID_TIMEOUT
    cl.setpoint(POS_ONLY, pos=(x_stop + 3.0, 2.0, -4.0))
    cl.wait(lambda: abs(cl.lpos().x - (x_stop + 3.0)) < 0.1 and abs(cl.lpos().y - 2.0) < 0.1
            and abs(cl.lpos().z + 4.0) < 0.1, 10, "position target")
    cl.pump(1.0)  # 4 s emulator time > GUID_TIMEOUT
    assert cl.lpos().x == pytest.approx(x_stop + 3.0, abs=0.1)
    assert v.counters.guided_timeouts == timeouts  # position targets never time out

    # LAND: descends at LAND_SPEED, lands, disarms
    cl.c.set_mode("LAND")
    assert cl.ack(M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
    cl.wait(lambda: cl.lpos().vz > 0.45, 5, "descending")
    cl.pump(0.3)
    assert cl.lpos().vz == pytest.approx(0.5, abs=0.03)  # LAND_SPEED 50 cm/s
    cl.wait(lambda: not cl.c.motors_armed(), 15, "landed and disarmed")
    assert cl.last["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_ON_GROUND
    assert v.counters.dropped == 0
    cl.c.close()
