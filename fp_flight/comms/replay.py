"""Replay protection of the team link: each sender's sequence numbers are accepted once
(a sliding window), and a datagram held back too long is refused.

Time: stamps are the sender's mission clock (ns), which need not agree with ours (each
``fp-flight fly`` process starts its own). Per sender the guard keeps the smallest
``receive time - stamp`` seen (clock offset plus the fastest delivery) and refuses as
``too_old`` a datagram that arrives more than ``max_age_s`` later than that (a delayed or
held-back replay; None disables).
"""

from __future__ import annotations

from fp_flight.clock import NS_PER_S
from fp_flight.comms.wire import Datagram, DropReason


class ReplayWindow:
    """Anti-replay sliding window per sender (RFC 4303 section 3.4.3 style): accepts a
    sequence number once, if it is newer than ``highest - size``."""

    def __init__(self, size: int = 256) -> None:
        if size < 1:
            raise ValueError("replay window size must be >= 1")
        self.size = int(size)
        self.highest = 0
        self._bits = 0  # bit i set: sequence highest - i seen

    def check(self, seq: int) -> bool:
        """True if ``seq`` would be accepted (does not record it)."""
        if seq <= 0:
            return False
        if seq > self.highest:
            return True
        off = self.highest - seq
        return off < self.size and not (self._bits >> off) & 1

    def accept(self, seq: int) -> bool:
        """Record ``seq``; False (and nothing recorded) if it is a replay or too old."""
        if not self.check(seq):
            return False
        if seq > self.highest:
            shift = seq - self.highest
            self._bits = ((self._bits << shift) | 1) & ((1 << self.size) - 1)
            self.highest = seq
        else:
            self._bits |= 1 << (self.highest - seq)
        return True


class ReplayGuard:
    """Per sender, the freshness check (see the module docstring) then a
    :class:`ReplayWindow` of ``window`` sequence numbers."""

    def __init__(self, window: int, max_age_s: float | None) -> None:
        self.window = int(window)
        self.max_age_s = max_age_s
        self._windows: dict[int, ReplayWindow] = {}
        self._fastest: dict[int, int] = {}  # per sender, min(receive time - stamp), ns

    def admit(self, d: Datagram, now_ns: int) -> DropReason | None:
        """None if authenticated datagram ``d``, received at ``now_ns`` (our clock), is
        fresh and new (its sequence number is then recorded); else why it is refused."""
        lag = now_ns - d.stamp_ns
        fastest = self._fastest.get(d.sender)
        if fastest is None or lag < fastest:
            fastest = self._fastest[d.sender] = lag
        if self.max_age_s is not None and lag - fastest > self.max_age_s * NS_PER_S:
            return DropReason.TOO_OLD
        window = self._windows.get(d.sender)
        if window is None:
            window = self._windows[d.sender] = ReplayWindow(self.window)
        if not window.accept(d.seq):
            return DropReason.REPLAY
        return None
