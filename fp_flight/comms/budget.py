"""Token bucket that holds a drone's radio traffic to its budget (bytes per second)."""

from __future__ import annotations

from fp_flight.clock import NS_PER_S


class TokenBucket:
    """``rate`` bytes/s refill, ``depth`` bytes capacity (the largest burst). Time is the
    mission clock in ns; the bucket starts full. ``charge`` may drive the level negative
    (traffic that must go out regardless, e.g. status); ``try_take`` only takes what is
    there, so gated traffic waits until the debt is repaid."""

    def __init__(self, rate: float, depth: float, now_ns: int = 0) -> None:
        if not rate > 0 or not depth > 0:
            raise ValueError("token bucket rate and depth must be > 0")
        self.rate = float(rate)
        self.depth = float(depth)
        self.level = float(depth)
        self._t = int(now_ns)

    def refill(self, now_ns: int) -> None:
        dt = max(0, int(now_ns) - self._t)
        self._t = max(self._t, int(now_ns))
        self.level = min(self.depth, self.level + self.rate * dt / NS_PER_S)

    def try_take(self, n: int, now_ns: int) -> bool:
        """Take ``n`` bytes if available."""
        self.refill(now_ns)
        if self.level >= n:
            self.level -= n
            return True
        return False

    def charge(self, n: int, now_ns: int) -> None:
        """Take ``n`` bytes unconditionally."""
        self.refill(now_ns)
        self.level -= n
