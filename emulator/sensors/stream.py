"""Scan transport over UDP: the wire format (the spec) and the emulator's sender.

This docstring is the specification; ``fp_flight/perception/scan_assembler.py`` implements
the receiving side against it without importing the emulator, and a real LiDAR driver
bridge may implement the sending side in any language.

Ports: the scans of drone ``i`` go to UDP port ``7400 + i`` (``SCAN_PORT_BASE``) of the
drone's companion computer (127.0.0.1 in the emulator). One scan (one LiDAR sweep or
one depth frame) travels as one or more datagrams ("chunks"), each at most
``max_datagram`` bytes (default 60,000: one loopback datagram; use 1,400 on a real
network to avoid IP fragmentation).

Datagram = 36-byte header + payload, all little-endian::

    offset size type     field
    0      4    bytes    magic, b"FPSC"
    4      1    uint8    version, 1
    5      1    uint8    flags, 0 (reserved; receivers ignore it)
    6      2    uint16   drone id
    8      4    uint32   sequence number of the scan (per drone; +1 per scan, wraps)
    12     2    uint16   chunk index, 0 .. chunk count - 1
    14     2    uint16   chunk count (>= 1)
    16     8    int64    stamp_ns: mission time of the scan start, ns
    24     4    uint32   total points in the scan
    28     4    uint32   index of this chunk's first point in the scan
    32     4    uint32   CRC-32 (zlib/IEEE) of header-with-this-field-zero + payload
    36     16n  float32  n points, each x, y, z (m, sensor frame: x forward, y left,
                         z up) then t (s since stamp_ns, deskew time), i.e. 4 x <f4

Chunks of one scan carry the same drone, sequence, chunk count, stamp and total; their
point ranges tile ``0 .. total``. An empty scan is one chunk with no points. A receiver
drops, and counts, datagrams that are short, not a multiple of 16 past the header,
carry another magic/version ("foreign"), fail the CRC or are inconsistent ("corrupt"),
repeat a chunk ("duplicate"), or belong to a scan it already delivered or gave up on
("late"); it gives up on ("incomplete") a partial scan once a newer scan of the same
drone completes or too many partial scans are pending. The CRC is no authentication:
a receiver follows one stream per drone (sequence numbers close to the newest, stamps
where the stream's period predicts them), counts scans off it as "outliers", and
re-syncs to a restarted sender only when its new stream keeps arriving while the old
one is silent; it removes NaN/inf points before delivering a scan.
"""

from __future__ import annotations

import socket
import struct
import zlib

import numpy as np

MAGIC = b"FPSC"
VERSION = 1
SCAN_PORT_BASE = 7400
HEADER = struct.Struct("<4sBBHIHHqIII")
POINT_BYTES = 16
DEFAULT_MAX_DATAGRAM = 60_000


def scan_port(drone: int) -> int:
    """UDP port of drone ``drone``'s scans."""
    return SCAN_PORT_BASE + int(drone)


def encode_scan(
    points: np.ndarray,
    times: np.ndarray,
    stamp_ns: int,
    drone: int = 0,
    seq: int = 0,
    max_datagram: int = DEFAULT_MAX_DATAGRAM,
) -> list[bytes]:
    """The datagrams of one scan (module doc). ``points`` (N, 3) m, ``times`` (N,) s."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    t = np.asarray(times, dtype=np.float32).reshape(-1)
    if t.shape[0] != pts.shape[0]:
        raise ValueError(f"{len(pts)} points but {len(t)} times")
    per_chunk = (max_datagram - HEADER.size) // POINT_BYTES
    if per_chunk < 1:
        raise ValueError(f"max_datagram {max_datagram} leaves no room for a point")
    n = len(pts)
    count = max(1, -(-n // per_chunk))
    if count > 0xFFFF:
        raise ValueError(f"a scan of {n} points needs {count} chunks (max 65535)")
    payload = np.empty((n, 4), "<f4")
    payload[:, :3] = pts
    payload[:, 3] = t
    raw = payload.tobytes()
    out = []
    for k in range(count):
        first = k * per_chunk
        body = raw[first * POINT_BYTES : min(n, first + per_chunk) * POINT_BYTES]
        fields = (MAGIC, VERSION, 0, drone & 0xFFFF, seq & 0xFFFFFFFF, k, count,
                  int(stamp_ns), n, first)
        crc = zlib.crc32(body, zlib.crc32(HEADER.pack(*fields, 0)))
        out.append(HEADER.pack(*fields, crc) + body)
    return out


class ScanSender:
    """Sends scans of one drone as UDP datagrams to ``target`` (host, port)."""

    def __init__(
        self,
        target: tuple[str, int] = ("127.0.0.1", SCAN_PORT_BASE),
        drone: int = 0,
        max_datagram: int = DEFAULT_MAX_DATAGRAM,
    ) -> None:
        self.target = (str(target[0]), int(target[1]))
        self.drone = int(drone)
        self.max_datagram = int(max_datagram)
        self.seq = 0
        self.datagrams_sent = 0
        self.send_errors = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 22)

    def send(self, points: np.ndarray, times: np.ndarray, stamp_ns: int) -> int:
        """Send one scan; returns the number of datagrams sent. A send that the OS
        refuses (no route, buffer full) is counted in ``send_errors``, not raised."""
        grams = encode_scan(points, times, stamp_ns, self.drone, self.seq, self.max_datagram)
        self.seq = (self.seq + 1) & 0xFFFFFFFF
        sent = 0
        for g in grams:
            try:
                self._sock.sendto(g, self.target)
                sent += 1
            except OSError:
                self.send_errors += 1
        self.datagrams_sent += sent
        return sent

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> ScanSender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
