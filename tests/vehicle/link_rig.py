"""A lockstep rig: the emulated autopilot and a VehicleLink joined by a byte pipe, and a
pilot's ground station on its own link to the vehicle."""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mav

from emulator.autopilot.config import VehicleConfig
from emulator.autopilot.vehicle import Vehicle
from emulator.clock import SimClock
from fp_flight.vehicle import LinkConfig, PipeTransport, VehicleLink

DT = 0.025


class Rig:
    """Steps vehicle and link together; ``cut`` drops all bytes both ways (link loss)."""

    def __init__(self, flavor: str, home=(2.0, 3.0, 0.0), params: dict | None = None,
                 **link_kw) -> None:
        self.clock = SimClock()
        self.vehicle = Vehicle(VehicleConfig(flavor=flavor, system_id=1, home_enu=home,
                                             params=params or {}), self.clock)
        ours, self.pipe = PipeTransport.pair()
        self.link = VehicleLink(ours, self.clock, LinkConfig(start_enu=home, **link_kw))
        self.cut = False
        self.tx: list = []
        self.rx: list = []
        self.link.on_message = lambda d, m: (self.tx if d == "tx" else self.rx).append(m)

    @property
    def t(self) -> float:
        return self.clock.now_ns() / 1e9

    def tick(self, each: Callable[[Rig], None] | None = None) -> None:
        self.clock.advance(int(DT * 1e9))
        data = self.pipe.recv()
        if data and not self.cut:
            self.vehicle.receive(data)
        self.vehicle.step(DT)
        out = self.vehicle.outgoing()
        if out and not self.cut:
            self.pipe.send(out)
        self.link.update()
        if each is not None:
            each(self)

    def run_until(self, cond: Callable[[Rig], bool], timeout_s: float,
                  each: Callable[[Rig], None] | None = None) -> bool:
        end = self.t + timeout_s
        while self.t < end:
            self.tick(each)
            if cond(self):
                return True
        return False

    def run_for(self, seconds: float, each: Callable[[Rig], None] | None = None) -> None:
        end = self.t + seconds
        while self.t < end:
            self.tick(each)


class Pilot:
    """A ground station (system 255) on its own MAVLink channel to the vehicle."""

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        self.buf = bytearray()
        self.mav = mav.MAVLink(self, srcSystem=255, srcComponent=190)

    def write(self, b: bytes) -> None:
        self.buf += b

    def set_mode(self, flavor_mode: tuple[float, float, float]) -> None:
        self.mav.command_long_send(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, *flavor_mode, 0, 0, 0, 0)
        self.rig.vehicle.receive(bytes(self.buf), link=1)
        self.buf.clear()

    def acks(self) -> list[int]:
        """MAV_RESULT of every DO_SET_MODE COMMAND_ACK the vehicle sent to this station."""
        return [m.result for m in self.rig.rx if m.get_type() == "COMMAND_ACK"
                and m.command == mav.MAV_CMD_DO_SET_MODE and m.target_system == 255]
