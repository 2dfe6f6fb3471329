"""Simulated time for the emulator: nanoseconds since the mission start.

Every timeout inside the emulator (heartbeats, offboard loss, GUID_TIMEOUT) reads this
clock, so runs with ``--speedup`` or in lockstep never fire them falsely. The object has
``now_ns()``, so it also serves as the onboard clock in lockstep missions.
"""

from __future__ import annotations

import time

NS_PER_S = 1_000_000_000
"""Nanoseconds per second: the one time constant of the emulator."""


class SimClock:
    """Lockstep clock: advanced explicitly by the harness."""

    def __init__(self, start_ns: int = 0) -> None:
        self._now = int(start_ns)

    def now_ns(self) -> int:
        return self._now

    def advance(self, dt_ns: int) -> None:
        if dt_ns < 0:
            raise ValueError("dt_ns must be >= 0")
        self._now += int(dt_ns)


class ScaledWallClock:
    """Real-time clock running ``speedup`` times faster than the wall clock."""

    def __init__(self, speedup: float = 1.0) -> None:
        if speedup <= 0:
            raise ValueError("speedup must be > 0")
        self.speedup = float(speedup)
        self._t0 = time.monotonic_ns()

    def now_ns(self) -> int:
        return int((time.monotonic_ns() - self._t0) * self.speedup)
