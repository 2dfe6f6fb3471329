"""The one source of time for onboard code.

Time is an ``int`` of nanoseconds since the mission start. Code never calls
``time.time()``; it reads ``clock.now_ns()`` from the object it was given, so that
lockstep emulator runs are deterministic. Any object with a ``now_ns() -> int`` method
is a clock (the emulator's simulated clock satisfies the protocol without importing it).
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable

NS_PER_S = 1_000_000_000


@runtime_checkable
class Clock(Protocol):
    """Anything that tells the mission time in nanoseconds."""

    def now_ns(self) -> int: ...


class MonotonicClock:
    """Wall-clock time for real flights: monotonic nanoseconds since construction."""

    def __init__(self) -> None:
        self._t0 = time.monotonic_ns()

    def now_ns(self) -> int:
        return time.monotonic_ns() - self._t0


class ManualClock:
    """A clock that only moves when told to (lockstep runs and tests)."""

    def __init__(self, start_ns: int = 0) -> None:
        self._now = int(start_ns)

    def now_ns(self) -> int:
        return self._now

    def advance(self, dt_ns: int) -> None:
        if dt_ns < 0:
            raise ValueError("dt_ns must be >= 0")
        self._now += int(dt_ns)

    def set(self, t_ns: int) -> None:
        if t_ns < self._now:
            raise ValueError("time cannot go backwards")
        self._now = int(t_ns)


def seconds(t_ns: int) -> float:
    """Nanoseconds to seconds."""
    return t_ns / NS_PER_S
