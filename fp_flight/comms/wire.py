"""Datagram wire format of the team link: a versioned header, a payload and an HMAC tag.

Layout (little endian)::

    b"FPCM" | u8 version | u8 type | u16 sender | u64 sequence | i64 stamp_ns | u32 length
    | payload (length bytes) | tag = HMAC-SHA256(team key, header + payload)[:16]

The tag is HMAC-SHA256 truncated to its first 16 bytes (128 bits; RFC 2104 section 5
allows truncation to no less than half the output). ``stamp_ns`` is the sender's mission
clock (ns since mission start), ``sequence`` counts the sender's datagrams from 1.
:func:`open_datagram` never raises: it returns the parsed :class:`Datagram` or a
:class:`DropReason` saying why the bytes were rejected.
"""

from __future__ import annotations

import enum
import hmac
import struct
from dataclasses import dataclass

MAGIC = b"FPCM"
WIRE_VERSION = 1
TAG_BYTES = 16
HEADER = struct.Struct("<4sBBHQqI")
OVERHEAD = HEADER.size + TAG_BYTES
"""Bytes every datagram adds to its payload (28-byte header + 16-byte tag)."""


class MsgType(enum.IntEnum):
    """Datagram types."""

    STATUS = 1
    TARGET = 2
    CHUNK = 3


class DropReason(enum.Enum):
    """Why a received datagram was not used (the counter names of the link statistics)."""

    SHORT = "short"  # shorter than header + tag
    BAD_MAGIC = "bad_magic"  # not this protocol
    BAD_VERSION = "bad_version"  # a wire version this build does not speak
    BAD_LENGTH = "bad_length"  # header length disagrees with the datagram size
    BAD_HMAC = "bad_hmac"  # forged, corrupt, or from outside the team (other key)
    BAD_TYPE = "bad_type"  # authenticated but of an unknown type
    SELF = "self"  # our own sender id (a loop, or a spoof with our key)
    REPLAY = "replay"  # sequence already seen or older than the window
    TOO_OLD = "too_old"  # stamp older than max_age (or further in the future)
    BAD_PAYLOAD = "bad_payload"  # authenticated but the payload does not parse
    BAD_DELTA = "bad_delta"  # reassembled map delta invalid or of another voxel size
    INCOMPLETE = "incomplete"  # chunks of a blob that never all arrived (counted per blob)


@dataclass(frozen=True)
class Datagram:
    """One authenticated datagram."""

    type: MsgType
    sender: int
    seq: int
    stamp_ns: int
    payload: bytes


def team_key_bytes(team_key: bytes | str) -> bytes:
    """The HMAC key: the bytes given, or the UTF-8 of a string. Empty keys are refused."""
    key = team_key.encode() if isinstance(team_key, str) else bytes(team_key)
    if not key:
        raise ValueError("team_key must not be empty")
    return key


def _tag(key: bytes, body: bytes) -> bytes:
    """Truncated HMAC-SHA256 of ``body`` (the one-shot C path of ``hmac.digest``)."""
    return hmac.digest(key, body, "sha256")[:TAG_BYTES]


def seal(key: bytes, type_: int, sender: int, seq: int, stamp_ns: int, payload: bytes) -> bytes:
    """Header + payload + truncated HMAC tag."""
    head = HEADER.pack(MAGIC, WIRE_VERSION, int(type_), int(sender), int(seq), int(stamp_ns),
                       len(payload))
    body = head + payload
    return body + _tag(key, body)


def open_datagram(key: bytes, data: bytes) -> Datagram | DropReason:
    """Check and parse ``data``; never raises."""
    if len(data) < OVERHEAD:
        return DropReason.SHORT
    magic, version, type_, sender, seq, stamp, length = HEADER.unpack_from(data)
    if magic != MAGIC:
        return DropReason.BAD_MAGIC
    if version != WIRE_VERSION:
        return DropReason.BAD_VERSION
    if length != len(data) - OVERHEAD:
        return DropReason.BAD_LENGTH
    body = data[:-TAG_BYTES]
    tag = _tag(key, body)
    if not hmac.compare_digest(tag, data[-TAG_BYTES:]):
        return DropReason.BAD_HMAC
    try:
        mtype = MsgType(type_)
    except ValueError:
        return DropReason.BAD_TYPE
    return Datagram(type=mtype, sender=sender, seq=seq, stamp_ns=stamp,
                    payload=bytes(data[HEADER.size:-TAG_BYTES]))

