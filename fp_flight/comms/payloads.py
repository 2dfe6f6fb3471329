"""Payload codecs of the team link's message types (world frame ENU metres, yaw in degrees
from +x counter-clockwise, times in ns since mission start).

Every ``decode_*`` raises ``ValueError`` on malformed bytes (the link counts it as
``bad_payload``); non-finite numbers are refused, so nothing NaN reaches the planner.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, field

import numpy as np

from fp_flight.fp.merge import ViewpointSet

_STATUS = struct.Struct("<3d3ffqBB")  # position, velocity, yaw, map version, flags, len(phase)
_ACK = struct.Struct("<Hq")
_PARTIAL = struct.Struct("<HIH")  # peer, blob id, number of parts; then a bitmap
_TARGET = struct.Struct("<B3df")
CHUNK_HEAD = struct.Struct("<BIHHHHqq")
_VP_HEAD = struct.Struct("<I")
_VP_ROW = np.dtype([("p", "<f4", 3), ("yaw", "<f4"), ("gain", "<f4"), ("src", "<i2")])
_HAS_TARGET = 1
_DONE = 2


@dataclass(frozen=True)
class PeerStatus:
    """A drone's pose and status. ``acks[j]``: the version of drone j's map up to which
    the sender has merged everything j had (j's deltas are cut from there).
    ``partial[j]`` = (blob id, number of parts, parts received) of the delta cut from j
    the sender is still missing parts of (j resends only those)."""

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_deg: float = 0.0
    phase: str = ""
    target: np.ndarray | None = None
    map_version: int = 0
    exploring_done: bool = False
    acks: dict[int, int] = field(default_factory=dict)
    partial: dict[int, tuple[int, int, frozenset[int]]] = field(default_factory=dict)


@dataclass(frozen=True)
class PeerTarget:
    """A drone's current target (world m) and yaw there; ``position`` None: no target."""

    position: np.ndarray | None
    yaw_deg: float = 0.0


class BlobKind(enum.IntEnum):
    """What a chunked blob carries."""

    DELTA = 1
    VIEWPOINTS = 2


@dataclass(frozen=True)
class ChunkHead:
    """Header of one chunk of a blob. A blob (``blob_id`` per sender and kind) has
    ``n_parts`` parts, each sent as ``count`` chunks; map-delta blobs carry the version
    range ``(base, cut]`` of the sender's map they cover (0 for viewpoints)."""

    kind: BlobKind
    blob_id: int
    part: int
    n_parts: int
    index: int
    count: int
    base: int
    cut: int


def encode_status(s: PeerStatus) -> bytes:
    phase = s.phase.encode()[:255]
    flags = (_HAS_TARGET if s.target is not None else 0) | (_DONE if s.exploring_done else 0)
    head = _STATUS.pack(*np.asarray(s.position, float).reshape(3),
                        *np.asarray(s.velocity, float).reshape(3), float(s.yaw_deg),
                        int(s.map_version), flags, len(phase))
    target = b"" if s.target is None else struct.pack("<3d", *np.asarray(s.target, float))
    acks = sorted(s.acks.items())[:255]
    partial = sorted(s.partial.items())[:255]
    out = [head, phase, target, bytes([len(acks)]),
           *(_ACK.pack(int(k), int(v)) for k, v in acks), bytes([len(partial)])]
    for peer, (blob, n_parts, done) in partial:
        bits = np.zeros(n_parts, bool)
        bits[[i for i in done if 0 <= i < n_parts]] = True
        out += [_PARTIAL.pack(int(peer), int(blob), int(n_parts)),
                np.packbits(bits, bitorder="little").tobytes()]
    return b"".join(out)


def decode_status(b: bytes) -> PeerStatus:
    if len(b) < _STATUS.size:
        raise ValueError("status too short")
    *vals, version, flags, n_phase = _STATUS.unpack_from(b)
    off = _STATUS.size
    phase = b[off:off + n_phase].decode(errors="replace")
    off += n_phase
    target = None
    if flags & _HAS_TARGET:
        if len(b) < off + 24:
            raise ValueError("status truncated")
        target = np.array(struct.unpack_from("<3d", b, off))
        off += 24
    if len(b) < off + 1:
        raise ValueError("status truncated")
    n_acks = b[off]
    off += 1
    if len(b) < off + n_acks * _ACK.size + 1:
        raise ValueError("status truncated in its acks")
    acks = dict(_ACK.iter_unpack(b[off:off + n_acks * _ACK.size]))
    off += n_acks * _ACK.size
    n_partial = b[off]
    off += 1
    partial = {}
    for _ in range(n_partial):
        if len(b) < off + _PARTIAL.size:
            raise ValueError("status truncated in its partial cuts")
        peer, blob, n_parts = _PARTIAL.unpack_from(b, off)
        off += _PARTIAL.size
        n_bytes = -(-n_parts // 8)
        if len(b) < off + n_bytes:
            raise ValueError("status truncated in its partial cuts")
        bits = np.unpackbits(np.frombuffer(b, np.uint8, n_bytes, off), bitorder="little")
        off += n_bytes
        partial[peer] = (blob, n_parts, frozenset(np.flatnonzero(bits[:n_parts]).tolist()))
    if off != len(b):
        raise ValueError("status has trailing bytes")
    arr = np.array(vals, float)
    if not np.all(np.isfinite(arr)) or (target is not None and not np.all(np.isfinite(target))):
        raise ValueError("status has non-finite numbers")
    if version < 0 or any(v < 0 for v in acks.values()):
        raise ValueError("status has a negative version")
    return PeerStatus(position=arr[:3], velocity=arr[3:6], yaw_deg=float(arr[6]), phase=phase,
                      target=target, map_version=int(version),
                      exploring_done=bool(flags & _DONE), acks=acks, partial=partial)


def encode_target(t: PeerTarget) -> bytes:
    if t.position is None:
        return _TARGET.pack(0, 0.0, 0.0, 0.0, float(t.yaw_deg))
    return _TARGET.pack(1, *np.asarray(t.position, float).reshape(3), float(t.yaw_deg))


def decode_target(b: bytes) -> PeerTarget:
    if len(b) != _TARGET.size:
        raise ValueError("target has the wrong length")
    has, x, y, z, yaw = _TARGET.unpack(b)
    if not all(np.isfinite((x, y, z, yaw))):
        raise ValueError("target has non-finite numbers")
    return PeerTarget(np.array([x, y, z]) if has else None, float(yaw))


def encode_viewpoints(v: ViewpointSet) -> bytes:
    """float32 positions, yaws (rad) and gains (bits), int16 sources."""
    rows = np.zeros(len(v), _VP_ROW)
    rows["p"] = np.asarray(v.positions, float).reshape(-1, 3)
    rows["yaw"] = v.yaws
    rows["gain"] = v.gains
    rows["src"] = v.source
    return _VP_HEAD.pack(len(v)) + rows.tobytes()


def decode_viewpoints(b: bytes) -> ViewpointSet:
    """Rows with non-finite numbers are dropped."""
    if len(b) < _VP_HEAD.size:
        raise ValueError("viewpoints too short")
    (n,) = _VP_HEAD.unpack_from(b)
    if len(b) != _VP_HEAD.size + n * _VP_ROW.itemsize:
        raise ValueError("viewpoints length does not match their count")
    rows = np.frombuffer(b, _VP_ROW, n, _VP_HEAD.size)
    ok = np.all(np.isfinite(rows["p"]), 1) & np.isfinite(rows["yaw"]) & np.isfinite(rows["gain"])
    rows = rows[ok]
    return ViewpointSet(rows["p"].astype(float), rows["yaw"].astype(float),
                        rows["gain"].astype(float), rows["src"].astype(int))


def encode_chunk(h: ChunkHead, data: bytes) -> bytes:
    return CHUNK_HEAD.pack(int(h.kind), h.blob_id, h.part, h.n_parts, h.index, h.count,
                           h.base, h.cut) + data


def decode_chunk(b: bytes) -> tuple[ChunkHead, bytes]:
    if len(b) < CHUNK_HEAD.size:
        raise ValueError("chunk too short")
    kind, blob, part, n_parts, index, count, base, cut = CHUNK_HEAD.unpack_from(b)
    h = ChunkHead(kind=BlobKind(kind), blob_id=blob, part=part, n_parts=n_parts, index=index,
                  count=count, base=base, cut=cut)
    if not (part < n_parts and index < count) or base < 0 or cut < base:
        raise ValueError("chunk header out of range")
    return h, b[CHUNK_HEAD.size:]
