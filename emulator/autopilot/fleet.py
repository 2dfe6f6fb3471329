"""Several vehicles on one clock, with per-step callbacks (worlds, LiDARs hook in here)."""

from __future__ import annotations

from collections.abc import Callable

from emulator.autopilot.config import Flavor, VehicleConfig
from emulator.autopilot.vehicle import Vehicle

StepCallback = Callable[[list[Vehicle], int], None]
"""``cb(vehicles, t_ns)``, called after every fleet step."""


class Fleet:
    """N vehicles (system ids 1..N) sharing ``clock``; ``step`` advances them all."""

    def __init__(self, vehicles: list[Vehicle], clock) -> None:
        self.vehicles = vehicles
        self.clock = clock
        self.callbacks: list[StepCallback] = []

    @classmethod
    def build(cls, n: int, flavor: Flavor, clock, spacing_m: float = 3.0, seed: int = 0,
              signing_key: bytes | str | None = None) -> Fleet:
        """N vehicles in a row along world x, ``spacing_m`` apart, all facing north."""
        vs = [Vehicle(VehicleConfig(flavor=flavor, system_id=i + 1,
                                    home_enu=(i * spacing_m, 0.0, 0.0), home_yaw_deg=90.0,
                                    seed=seed + i, signing_key=signing_key), clock)
              for i in range(n)]
        return cls(vs, clock)

    def step(self, dt_s: float) -> None:
        """Step every vehicle by ``dt_s`` (clock already advanced), then the callbacks."""
        for v in self.vehicles:
            v.step(dt_s)
        t = self.clock.now_ns()
        for cb in self.callbacks:
            cb(self.vehicles, t)
