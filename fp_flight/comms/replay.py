"""Replay protection of the team link: per sender and boot, each sequence number is
accepted once (a sliding window), a datagram held back too long is refused, and what no
genuine sender can send (an absurd sequence number or stamp) is refused without moving
anything.

Sequence numbers: valid ones are 1 .. :data:`~fp_flight.comms.wire.MAX_SEQ` (else
``bad_seq``). One may run ahead of the highest seen by at most :data:`MAX_SEQ_JUMP` plus
:data:`MAX_SEQ_RATE` per second that the sender has not been heard (our clock; from our
start for a sender never heard): a sender cannot have sent more, so a number beyond is
``seq_jump``. Either way the datagram is dropped in O(window) and the window stays put.

Time: stamps are the sender's mission clock (ns), which need not agree with ours (each
``fp-flight fly`` process starts its own). Per sender boot the guard keeps the smallest
``receive time - stamp`` admitted (clock offset plus the fastest delivery) and refuses as
``too_old`` a datagram that arrives more than ``max_age_s`` later than that (a delayed or
held-back replay), as ``bad_stamp`` one stamped more than ``max_age_s`` ahead of it while
that boot is heard (an absurd stamp would otherwise make every genuine datagram look old).
If nothing of the boot was admitted for ``quiet_s`` (say the first datagram heard had been
held back), such a datagram is admitted and the estimate follows it. ``max_age_s`` None
disables both stamp checks.

Restarts: a drone whose process restarts has a new boot, its sequence numbers and clock
start again. A boot not seen before is taken as the sender's new life once its current one
has not been heard for ``quiet_s`` (before that: ``restart``); a past boot's windows and
clock estimates are kept (the last :data:`MAX_LIVES`), so its datagrams stay replays.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

from fp_flight.clock import NS_PER_S
from fp_flight.comms.wire import MAX_SEQ, Datagram, DropReason

MAX_SEQ_JUMP = 2**20
"""Sequence numbers a sender may run ahead of the highest seen at any time."""
MAX_SEQ_RATE = 1_000_000
"""Datagrams per second (of our clock since the sender was last heard) by which the
allowed jump grows: far above any budget (1 MB/s of 48-byte datagrams is 21,000/s)."""
MAX_LIVES = 4
"""Boots remembered per sender."""


class ReplayWindow:
    """Anti-replay sliding window per sender (RFC 4303 section 3.4.3 style): accepts a
    sequence number once, if it is newer than ``highest - size`` and at most ``max_ahead``
    above ``highest``. Every call costs O(size) at most."""

    def __init__(self, size: int = 256) -> None:
        if size < 1:
            raise ValueError("replay window size must be >= 1")
        self.size = int(size)
        self.highest = 0
        self._bits = 0  # bit i set: sequence highest - i seen

    def refusal(self, seq: int, max_ahead: int = MAX_SEQ_JUMP) -> DropReason | None:
        """Why ``seq`` would be refused (``bad_seq``, ``seq_jump``, ``replay``), or None
        if it would be accepted; records nothing."""
        if not 1 <= seq <= MAX_SEQ:
            return DropReason.BAD_SEQ
        if seq > self.highest:
            return DropReason.SEQ_JUMP if seq - self.highest > max_ahead else None
        off = self.highest - seq
        if off < self.size and not (self._bits >> off) & 1:
            return None
        return DropReason.REPLAY

    def check(self, seq: int, max_ahead: int = MAX_SEQ_JUMP) -> bool:
        """True if ``seq`` would be accepted (does not record it)."""
        return self.refusal(seq, max_ahead) is None

    def accept(self, seq: int, max_ahead: int = MAX_SEQ_JUMP) -> bool:
        """Record ``seq``; False (and nothing recorded) if it is refused."""
        if not self.check(seq, max_ahead):
            return False
        if seq > self.highest:
            shift = seq - self.highest
            if shift >= self.size:
                self._bits = 1
            else:
                self._bits = ((self._bits << shift) | 1) & ((1 << self.size) - 1)
            self.highest = seq
        else:
            self._bits |= 1 << (self.highest - seq)
        return True


@dataclass
class _Life:
    """One boot of a sender: its window, its smallest admitted ``receive - stamp`` (ns),
    when it was last admitted (our clock, ns)."""

    window: ReplayWindow
    fastest: int | None = None
    last_ns: int | None = None


@dataclass
class _Sender:
    boot: int | None = None  # the current boot
    last_ns: int | None = None  # last admitted datagram of any boot, our clock
    lives: OrderedDict[int, _Life] = field(default_factory=OrderedDict)


class ReplayGuard:
    """Per sender and boot, the stamp checks then a :class:`ReplayWindow` of ``window``
    sequence numbers (see the module docstring; ``max_age_s``, ``quiet_s`` in seconds)."""

    def __init__(self, window: int, max_age_s: float | None, quiet_s: float) -> None:
        self.window = int(window)
        self.max_age_ns = None if max_age_s is None else int(max_age_s * NS_PER_S)
        self.quiet_ns = int(quiet_s * NS_PER_S)
        self._senders: dict[int, _Sender] = {}

    def admit(self, d: Datagram, now_ns: int) -> DropReason | None:
        """None if authenticated datagram ``d``, received at ``now_ns`` (our clock), is
        fresh and new (it is then recorded); else why it is refused (nothing recorded)."""
        if not 1 <= d.seq <= MAX_SEQ:
            return DropReason.BAD_SEQ
        s = self._senders.get(d.sender)
        if s is None:
            s = self._senders[d.sender] = _Sender()
        quiet = s.last_ns is None or now_ns - s.last_ns >= self.quiet_ns
        if d.boot != s.boot and not quiet:
            return DropReason.RESTART
        life = s.lives.get(d.boot)
        if life is None:
            life = _Life(ReplayWindow(self.window))
        refused = self._stamp_refusal(life, d.stamp_ns, now_ns)
        if refused is not None:
            return refused
        silent_s = max(0, now_ns - (s.last_ns or 0)) / NS_PER_S
        ahead = MAX_SEQ_JUMP + int(MAX_SEQ_RATE * silent_s)
        refused = life.window.refusal(d.seq, ahead)
        if refused is not None:
            return refused
        life.window.accept(d.seq, ahead)
        lag = now_ns - d.stamp_ns
        life.fastest = lag if life.fastest is None else min(life.fastest, lag)
        life.last_ns = s.last_ns = now_ns
        s.boot = d.boot
        s.lives[d.boot] = life
        s.lives.move_to_end(d.boot)
        while len(s.lives) > MAX_LIVES:
            s.lives.popitem(last=False)
        return None

    def _stamp_refusal(self, life: _Life, stamp_ns: int, now_ns: int) -> DropReason | None:
        if self.max_age_ns is None or life.fastest is None:
            return None
        lag = now_ns - stamp_ns
        if lag - life.fastest > self.max_age_ns:
            return DropReason.TOO_OLD
        heard = life.last_ns is not None and now_ns - life.last_ns < self.quiet_ns
        if life.fastest - lag > self.max_age_ns and heard:
            return DropReason.BAD_STAMP
        return None
