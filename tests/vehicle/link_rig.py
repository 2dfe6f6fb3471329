"""A lockstep rig: the emulated autopilot and a VehicleLink joined by a byte pipe."""

from __future__ import annotations

from collections.abc import Callable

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
        self.link.on_message = lambda d, m: self.tx.append(m) if d == "tx" else None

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
