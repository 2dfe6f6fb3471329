"""The receiving side of the UDP scan format: datagrams -> scans, every drop counted.

The format is specified in the docstring of ``emulator/sensors/stream.py`` (36-byte
header: magic ``FPSC``, version 1, drone id, sequence, chunk index/count, stamp_ns,
point count, first point, CRC-32; then x, y, z, t float32 per point); this module
re-implements the decoder from that spec and does not import the emulator.

A CRC-32 is not authentication: anyone on the network can send a well-formed scan. So
the sequence number alone never decides what the stream is. :class:`ScanAssembler`
follows one stream per drone:

- **in the stream**: a scan from ``BEHIND`` sequence numbers behind to ``WINDOW`` ahead
  of the newest scan settled (delivered or given up) whose stamp lies where the stream's
  ``RECENT`` delivered scans put it: the median of their predictions with the stream's
  stamp step per sequence step (the median of its own steps once it has shown two; until
  then the sensor's period, which the agent gives from the mission's ``sensor.rate``),
  from 3/4 of a step earlier to half a step, or ``MAX_SKIPPED`` frames, later. With
  neither, a stamp no earlier than the newest's (less ``STAMP_SLACK_NS``) and no more
  than ``MAX_STAMP_STEP_NS`` per sequence step later. Its chunks are reassembled and the scan
  delivered; a forged scan that passes (one that guessed the stream's stamps) is one more
  scan, it does not displace the stream.
- **late**: a chunk of a scan already settled (same sequence and stamp): dropped.
- **outlier**: anything else (far ahead or behind, an implausible stamp). Outlier chunks
  are reassembled apart (they can never push a scan of the stream out), and a complete
  outlier scan is dropped and counted, unless it is the ``CONFIRM``-th scan of a run of
  outliers (each up to ``RUN_GAP`` sequence numbers after the previous one, stamps
  advancing on the run's own line) that arrives while the stream has been silent for
  ``QUIET_PERIODS`` of its own scan periods (median of its recent arrival intervals;
  between ``QUIET_MIN_S`` and ``QUIET_MAX_S``): that is a restarted (or jumped) sender,
  and the assembler re-syncs to it (``resyncs``, the run's stamps giving the new stream
  its step) and delivers the scan. One forged scan far ahead is one outlier; a driver
  restarting from seq 0 is delivered from its third scan; a forged run sent while the
  genuine stream keeps arriving never takes over. A sensor that runs at another rate
  than the mission says is followed after one re-sync (``QUIET_MIN_S`` after its first).

Memory is bounded: at most ``max_pending`` partial scans per drone in the stream and as
many outliers, at most ``MAX_PENDING_BYTES`` of chunks in all, ``MAX_STREAMS`` drones
followed (the least recently heard is forgotten), and a scan's chunks may not hold more
points than its header's total.
"""

from __future__ import annotations

import statistics
import struct
import time
import zlib
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fp_flight.clock import NS_PER_S
from fp_flight.perception.scan import Scan

MAGIC = b"FPSC"
VERSION = 1
SCAN_PORT_BASE = 7400
HEADER = struct.Struct("<4sBBHIHHqIII")
POINT_BYTES = 16
MAX_POINTS = 1 << 22
"""Most points a scan may announce (4 x the mission's largest ``sensor.points``)."""
MAX_PENDING_BYTES = 128 << 20
"""Most bytes of chunks held in partial scans, all drones together."""
MAX_STREAMS = 64
"""Most drones whose streams are followed at once."""
WINDOW = 256
"""Sequence numbers ahead of the newest settled scan that still belong to the stream."""
MAX_STAMP_STEP_NS = 10 * NS_PER_S
"""Largest stamp advance per sequence step of a stream (a scan at >= 0.1 Hz), ns."""
STAMP_SLACK_NS = NS_PER_S
"""Tolerance on stamps going backwards within a stream, ns."""
CONFIRM = 3
"""Outlier scans in a run that make a restarted stream."""
RUN_GAP = 4
"""Largest sequence step between consecutive scans of an outlier run."""
MAX_RUNS = 8
"""Outlier runs followed per drone."""
QUIET_PERIODS = 2.5
QUIET_MIN_S, QUIET_MAX_S = 0.25, 5.0
DEFAULT_PERIOD_S = 0.1
"""Scan period assumed before a stream has shown its own (s)."""
SETTLED = 64
"""Settled scans remembered per drone (to tell late chunks)."""
BEHIND = 16
"""Sequence numbers behind the newest scan that may still belong to the stream."""
RECENT = 8
"""Delivered scans whose (sequence, stamp) predict the stream's next stamps."""
STAMP_JITTER_NS = 2_000_000
"""Stamp jitter tolerated beyond half a period, ns."""
MAX_SKIPPED = 4
"""Sensor frames a stream may skip without skipping a sequence number."""
_MASK = 0xFFFFFFFF


def _on_line(stamp: int, expect: float, period: float) -> bool:
    """A stamp (ns) where a stream with this period expects it: from 3/4 of a period
    earlier (a sender catching up after late sweeps) to half a period, or up to
    ``MAX_SKIPPED`` frames, later."""
    return (expect - 0.75 * period - STAMP_JITTER_NS <= stamp
            <= expect + (0.5 + MAX_SKIPPED) * period + STAMP_JITTER_NS)


def _signed(x: int) -> int:
    """A sequence difference modulo 2^32 as a signed number."""
    return ((x + (1 << 31)) & _MASK) - (1 << 31)


@dataclass
class ScanSourceStats:
    """Counters of a source. ``scans``: delivered; ``datagrams``: received (UDP);
    ``resyncs``: times a UDP source followed a restarted or jumped stream. The rest are
    dropped: ``corrupt`` (bad CRC, sizes, inconsistent chunks, undecodable log
    messages), ``foreign`` (not this format or another drone), ``duplicate``, ``late``
    (chunks of a scan already delivered or given up), ``incomplete`` (scans of the stream
    given up with chunks missing), ``outliers`` (scans off the stream's sequence or
    stamps, complete or not), ``overflow`` (scans dropped because the queue was full),
    ``nonfinite_points`` (NaN/inf points removed from delivered scans); ``errors``:
    datagrams whose handling raised (a bug: the UDP receiver counts it and carries on)."""

    scans: int = 0
    datagrams: int = 0
    corrupt: int = 0
    foreign: int = 0
    duplicate: int = 0
    late: int = 0
    incomplete: int = 0
    outliers: int = 0
    overflow: int = 0
    resyncs: int = 0
    nonfinite_points: int = 0
    errors: int = 0

    DROPPED = ("corrupt", "foreign", "duplicate", "late", "incomplete", "outliers",
               "overflow", "errors")
    """The fields that count datagrams, messages or scans dropped (NaN points are not)."""

    @property
    def dropped(self) -> int:
        """Datagrams/messages/scans dropped for any reason (not counting NaN points)."""
        return sum(getattr(self, name) for name in self.DROPPED)

    def drops(self) -> dict[str, int]:
        """What was dropped, by reason, plus the NaN/inf points removed."""
        return {name: getattr(self, name) for name in (*self.DROPPED, "nonfinite_points")}


def finite_scan(stats: ScanSourceStats, stamp_ns: int, xyzt: np.ndarray, drone: int) -> Scan:
    """A Scan from (N, 4) x, y, z, t float32, non-finite rows removed and counted."""
    ok = np.isfinite(xyzt).all(axis=1)
    bad = int(ok.size - np.count_nonzero(ok))
    if bad:
        stats.nonfinite_points += bad
        xyzt = xyzt[ok]
    return Scan(
        stamp_ns=int(stamp_ns),
        points=np.ascontiguousarray(xyzt[:, :3], dtype=np.float32),
        times=np.ascontiguousarray(xyzt[:, 3], dtype=np.float32),
        sensor_id=int(drone),
    )


@dataclass
class _Partial:
    count: int
    stamp_ns: int
    total: int
    outlier: bool
    points: int = 0
    nbytes: int = 0
    chunks: dict[int, tuple[int, bytes]] = field(default_factory=dict)


@dataclass
class _Run:
    """A run of complete outlier scans: the (sequence, stamp ns) of its last
    ``CONFIRM``, and how many."""

    scans: deque[tuple[int, int]]
    n: int = 1

    def extends(self, seq: int, stamp: int) -> bool:
        """Whether a scan continues the run: a few sequence numbers on, its stamp later
        (by at most ``MAX_STAMP_STEP_NS`` per step) and, once the run has a stamp step of
        its own, on its line."""
        q1, t1 = self.scans[-1]
        step = (seq - q1) & _MASK
        if not 0 < step <= RUN_GAP or not t1 < stamp <= t1 + step * MAX_STAMP_STEP_NS:
            return False
        if len(self.scans) < 2:
            return True
        q0, t0 = self.scans[-2]
        period = (t1 - t0) / ((q1 - q0) & _MASK)
        return _on_line(stamp, t1 + step * period, period)


@dataclass
class _Stream:
    """What the assembler knows of one drone's stream."""

    newest: int | None = None  # sequence of the newest settled scan
    stamp_ns: int = 0  # its stamp
    last_s: float | None = None  # receiver time of the last scan delivered (s)
    intervals: deque[float] = field(default_factory=lambda: deque(maxlen=8))
    recent: deque[tuple[int, int]] = field(default_factory=lambda: deque(maxlen=RECENT))
    settled: OrderedDict[tuple[int, int], None] = field(default_factory=OrderedDict)
    runs: list[_Run] = field(default_factory=list)
    prior_ns: float | None = None  # the sensor's scan period, if known (ns)

    def ahead(self, seq: int) -> int:
        """Sequence numbers ``seq`` lies ahead of the newest (negative: behind)."""
        return _signed(seq - (self.newest or 0))

    def period_ns(self) -> float | None:
        """The stream's stamp step per sequence step, ns: the median over its recent
        scans once they show two steps, else the sensor's period if known, else the one
        step shown (None before two scans)."""
        pts = sorted((self.ahead(q), t) for q, t in self.recent)
        steps = [(t1 - t0) / (q1 - q0)
                 for (q0, t0), (q1, t1) in zip(pts, pts[1:], strict=False)
                 if q1 > q0 and t1 > t0]
        if len(steps) >= 2 or (steps and self.prior_ns is None):
            return statistics.median(steps)
        return self.prior_ns

    def fits(self, seq: int, stamp: int) -> bool:
        """Whether a scan (sequence, stamp ns) continues this stream (module doc)."""
        if self.newest is None:
            return True
        d = self.ahead(seq)
        if not -BEHIND < d <= WINDOW:
            return False
        period = self.period_ns()
        if period is None:  # too few scans yet: stamps only roughly in order
            return (self.stamp_ns + min(d, 0) * MAX_STAMP_STEP_NS - STAMP_SLACK_NS <= stamp
                    <= self.stamp_ns + max(d, 0) * MAX_STAMP_STEP_NS + STAMP_SLACK_NS)
        anchors = self.recent or [(self.newest, self.stamp_ns)]
        expect = statistics.median([t + _signed(seq - q) * period for q, t in anchors])
        return _on_line(stamp, expect, period)

    def remember(self, seq: int, stamp: int) -> None:
        self.settled[(seq, stamp)] = None
        while len(self.settled) > SETTLED:
            self.settled.popitem(last=False)

    def quiet(self, now_s: float) -> bool:
        """The stream has been silent for ``QUIET_PERIODS`` of its scan periods."""
        if self.last_s is None:
            return True
        period = statistics.median(self.intervals) if self.intervals else DEFAULT_PERIOD_S
        need = min(max(QUIET_PERIODS * period, QUIET_MIN_S), QUIET_MAX_S)
        return now_s - self.last_s >= need

    def extend_run(self, seq: int, stamp: int) -> _Run:
        """The outlier run this complete outlier scan continues (or a new one)."""
        for run in self.runs:
            if run.extends(seq, stamp):
                run.scans.append((seq, stamp))
                run.n += 1
                return run
        run = _Run(deque([(seq, stamp)], maxlen=CONFIRM))
        self.runs.append(run)
        del self.runs[:-MAX_RUNS]
        return run


class ScanAssembler:
    """Reassembles scans from datagrams of the UDP format, following one stream per drone
    (module doc) and counting every drop in ``stats``; ``drone`` (if not None) is the
    only drone id accepted; ``clock`` gives the receiver's time in seconds (monotonic);
    ``period_s``: the sensor's scan period if known (:meth:`expect_period`)."""

    def __init__(self, stats: ScanSourceStats, drone: int | None = None, max_pending: int = 4,
                 clock: Callable[[], float] = time.monotonic,
                 period_s: float | None = None) -> None:
        self.stats = stats
        self.drone = drone
        self.max_pending = max_pending
        self.clock = clock
        self._pending: dict[tuple[int, int, int], _Partial] = {}  # (drone, seq, stamp)
        self._bytes = 0
        self._streams: OrderedDict[int, _Stream] = OrderedDict()
        self._prior_ns: float | None = None
        if period_s is not None:
            self.expect_period(period_s)

    def expect_period(self, period_s: float) -> None:
        """The sensor's scan period (s, from the mission's rate): the stamp step per
        sequence step of every stream, known before its first scans (a stream can then
        not be led astray by a forged scan among its first)."""
        if not 0 < period_s <= 60:
            raise ValueError(f"scan period {period_s} s out of (0, 60]")
        self._prior_ns = period_s * NS_PER_S
        for stream in self._streams.values():
            stream.prior_ns = self._prior_ns

    def _stream(self, drone: int) -> _Stream:
        s = self._streams.get(drone)
        if s is None:
            s = self._streams[drone] = _Stream(prior_ns=self._prior_ns)
            while len(self._streams) > MAX_STREAMS:
                old, _ = self._streams.popitem(last=False)
                for key in [k for k in self._pending if k[0] == old]:
                    self._drop(key)
        self._streams.move_to_end(drone)
        return s

    def feed(self, data: bytes, now_s: float | None = None) -> Scan | None:
        """One datagram in (received at ``now_s``, s; default the clock); a completed scan
        of the stream out (or None)."""
        self.stats.datagrams += 1
        if len(data) < HEADER.size or data[:4] != MAGIC:
            self.stats.foreign += 1
            return None
        magic, version, flags, drone, seq, index, count, stamp, total, first, crc = (
            HEADER.unpack_from(data))
        if version != VERSION or (self.drone is not None and drone != self.drone):
            self.stats.foreign += 1
            return None
        body = data[HEADER.size:]
        head0 = HEADER.pack(magic, version, flags, drone, seq, index, count, stamp, total,
                            first, 0)
        n = len(body) // POINT_BYTES
        if (len(body) % POINT_BYTES or zlib.crc32(body, zlib.crc32(head0)) != crc
                or count < 1 or index >= count or total > MAX_POINTS or first + n > total):
            self.stats.corrupt += 1
            return None
        stream = self._stream(drone)
        if (seq, stamp) in stream.settled:
            self.stats.late += 1
            return None
        key = (drone, seq, stamp)
        part = self._pending.get(key)
        if part is None:
            part = _Partial(count, stamp, total, outlier=not stream.fits(seq, stamp))
            self._pending[key] = part
            self._evict(drone, part.outlier)
        elif (part.count, part.total) != (count, total):
            self.stats.corrupt += 1
            return None
        if index in part.chunks:
            self.stats.duplicate += 1
            return None
        if part.points + n > part.total:  # overlapping chunks: more points than announced
            self.stats.corrupt += 1
            return None
        part.chunks[index] = (first, body)
        part.points += n
        part.nbytes += len(body)
        self._bytes += len(body)
        self._budget(key)
        if key not in self._pending or len(part.chunks) < count:
            return None
        self._drop(key, count=False)
        return self._complete(drone, seq, stream, part,
                              self.clock() if now_s is None else now_s)

    def _complete(self, drone: int, seq: int, stream: _Stream, part: _Partial,
                  now_s: float) -> Scan | None:
        """A scan with all its chunks: delivered, re-synced to, or dropped."""
        firsts = sorted(part.chunks.values())
        pos = 0
        for f, b in firsts:
            if f != pos:
                break
            pos += len(b) // POINT_BYTES
        stamp = part.stamp_ns
        stream.remember(seq, stamp)
        if pos != part.total:
            self.stats.corrupt += 1
            if not part.outlier:
                self._settle(drone, seq, stamp, stream)
            return None
        if part.outlier:
            run = stream.extend_run(seq, stamp)
            if run.n < CONFIRM or not stream.quiet(now_s):
                self.stats.outliers += 1
                return None
            self.stats.resyncs += 1  # a restarted (or jumped) sender: follow it
            stream.runs.clear()
            stream.intervals.clear()
            stream.recent.clear()
            stream.recent.extend(run.scans)  # its stamp step, measured
            self._settle(drone, seq, stamp, stream, resync=True)
        else:
            stream.recent.append((seq, stamp))
            self._settle(drone, seq, stamp, stream)
        if stream.last_s is not None:
            stream.intervals.append(now_s - stream.last_s)
        stream.last_s = now_s
        xyzt = np.frombuffer(b"".join(b for _, b in firsts), dtype="<f4").reshape(-1, 4)
        self.stats.scans += 1
        return finite_scan(self.stats, stamp, xyzt, drone)

    def _settle(self, drone: int, seq: int, stamp: int, stream: _Stream,
                resync: bool = False) -> None:
        """``seq`` is done: if it is the stream's newest scan, give up the stream's older
        partial scans; on a re-sync all of the old stream's, and the outliers that fit
        the new stream join it."""
        if resync or stream.newest is None or stream.ahead(seq) > 0:
            stream.newest, stream.stamp_ns = seq, stamp
        for key in [k for k, p in self._pending.items() if k[0] == drone and not p.outlier]:
            if resync or 0 < _signed(stream.newest - key[1]):
                self._drop(key)
        if resync:
            for key, p in self._pending.items():
                if key[0] == drone and stream.fits(key[1], key[2]):
                    p.outlier = False

    def _drop(self, key: tuple[int, int, int], count: bool = True) -> None:
        """Forget a partial scan; ``count``: as given up (incomplete, or outlier), and
        remembered as settled (its late chunks are ``late``)."""
        part = self._pending.pop(key)
        self._bytes -= part.nbytes
        if not count:
            return
        if part.outlier:
            self.stats.outliers += 1
        else:
            self.stats.incomplete += 1
        stream = self._streams.get(key[0])
        if stream is not None:
            stream.remember(key[1], key[2])

    def _evict(self, drone: int, outlier: bool) -> None:
        """Keep at most ``max_pending`` partial scans of ``drone`` of this kind (stream or
        outlier); drop the oldest."""
        keys = [k for k, p in self._pending.items() if k[0] == drone and p.outlier == outlier]
        for key in keys[: max(0, len(keys) - self.max_pending)]:
            self._drop(key)

    def _budget(self, keep: tuple[int, int, int]) -> None:
        """Stay within ``MAX_PENDING_BYTES``: drop outlier partials first, then the
        stream's, oldest first (``keep``, the one just fed, last)."""
        if self._bytes <= MAX_PENDING_BYTES:
            return
        order = sorted(self._pending, key=lambda k: (k == keep, not self._pending[k].outlier))
        for key in order:
            if self._bytes <= MAX_PENDING_BYTES:
                return
            self._drop(key)

    def flush(self) -> None:
        """Give up every partial scan (on close)."""
        for key in list(self._pending):
            self._drop(key)
