"""Datagram wire format of the team link: a versioned header, a payload and an HMAC tag.

Layout (little endian)::

    b"FPCM" | u8 version | u8 type | u16 sender | u32 boot | u64 sequence | i64 stamp_ns
    | u32 length | payload (length bytes) | tag = HMAC-SHA256(team key, header + payload)[:16]

The tag is HMAC-SHA256 truncated to its first 16 bytes (128 bits; RFC 2104 section 5
allows truncation to no less than half the output). ``boot`` is drawn at random when the
sender's link opens (one per life of the process: a restarted drone has a new one),
``sequence`` counts the sender's datagrams of that boot from 1 (a valid one is at most
:data:`MAX_SEQ`), ``stamp_ns`` is the sender's mission clock (ns since its start).
:func:`open_datagram` never raises: it returns the parsed :class:`Datagram` or a
:class:`DropReason` saying why the bytes were rejected.
"""

from __future__ import annotations

import enum
import hmac
import struct
from dataclasses import dataclass

MAGIC = b"FPCM"
WIRE_VERSION = 2
TAG_BYTES = 16
HEADER = struct.Struct("<4sBBHIQqI")
OVERHEAD = HEADER.size + TAG_BYTES
"""Bytes every datagram adds to its payload (32-byte header + 16-byte tag)."""
MAX_SEQ = 2**63 - 1
"""Largest valid sequence number: a sender counts from 1 and never gets near it (2**63
datagrams at a million a second take 292,000 years); 0 and larger ones are ``bad_seq``."""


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
    BAD_SEQ = "bad_seq"  # sequence number 0 or above MAX_SEQ
    SEQ_JUMP = "seq_jump"  # sequence further ahead than the sender can have sent
    REPLAY = "replay"  # sequence already seen or older than the window
    TOO_OLD = "too_old"  # stamp older than max_age
    BAD_STAMP = "bad_stamp"  # stamp further ahead than the sender's clock can be
    RESTART = "restart"  # a new boot of a sender whose current one still talks
    BAD_PAYLOAD = "bad_payload"  # authenticated but the payload does not parse
    BAD_DELTA = "bad_delta"  # reassembled map delta invalid or of another voxel size
    INCOMPLETE = "incomplete"  # chunks of a blob that never all arrived (counted per blob)


@dataclass(frozen=True)
class Datagram:
    """One authenticated datagram."""

    type: MsgType
    sender: int
    boot: int
    seq: int
    stamp_ns: int
    payload: bytes


def _tag(key: bytes, body: bytes) -> bytes:
    """Truncated HMAC-SHA256 of ``body`` (the one-shot C path of ``hmac.digest``)."""
    return hmac.digest(key, body, "sha256")[:TAG_BYTES]


def seal(key: bytes, type_: int, sender: int, seq: int, stamp_ns: int, payload: bytes,
         boot: int = 0) -> bytes:
    """Header + payload + truncated HMAC tag (``boot``: the sender's, see the module
    docstring)."""
    head = HEADER.pack(MAGIC, WIRE_VERSION, int(type_), int(sender), int(boot), int(seq),
                       int(stamp_ns), len(payload))
    body = head + payload
    return body + _tag(key, body)


def open_datagram(key: bytes, data: bytes) -> Datagram | DropReason:
    """Check and parse ``data``; never raises."""
    if len(data) < OVERHEAD:
        return DropReason.SHORT
    magic, version, type_, sender, boot, seq, stamp, length = HEADER.unpack_from(data)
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
    return Datagram(type=mtype, sender=sender, boot=boot, seq=seq, stamp_ns=stamp,
                    payload=bytes(data[HEADER.size:-TAG_BYTES]))

