"""pymavlink set up for the emulator: MAVLink 2, ``ardupilotmega`` dialect (a superset of
``common``), plus a byte sink that collects outgoing frames.

Importing this module sets ``MAVLINK20=1`` before pymavlink loads its dialect, so every
frame the emulator sends is MAVLink 2.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import struct

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mavlink = mavutil.mavlink
"""The pymavlink dialect module (``MAVLink``, message classes, enums)."""
mcrf4xx = getattr(mavlink, "mcrf4xx", None)
"""fastcrc's CRC-16/MCRF4XX when pymavlink found it (it is a pymavlink dependency)."""

SIGNING_EPOCH_UNIX_S = 1420070400
"""MAVLink 2 signing timestamps count 10 us ticks since 2015-01-01 00:00 UTC."""


class FrameSink:
    """File-like object pymavlink writes packed frames to; keeps frame boundaries."""

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.frames.append(bytes(data))

    def drain(self) -> list[bytes]:
        out, self.frames = self.frames, []
        return out


def signing_secret(key: bytes | str) -> bytes:
    """The 32-byte MAVLink 2 secret: raw 32 bytes as given, else SHA-256 of a passphrase
    (what MAVProxy's ``signing setup PASSPHRASE`` does)."""
    if isinstance(key, bytes) and len(key) == 32:
        return key
    raw = key.encode() if isinstance(key, str) else bytes(key)
    return hashlib.sha256(raw).digest()


class Codec(mavlink.MAVLink):
    """pymavlink's codec, checking an incoming signature before its timestamp.

    pymavlink records a stream's timestamp before it compares the signature, so one frame
    signed with any key and a far-future timestamp makes every later genuine frame of that
    (link id, system, component) stream "old". The MAVLink C library (what PX4 and
    ArduPilot run) compares the signature first; so does this."""

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        s = self.signing
        h = hashlib.sha256(s.secret_key)
        h.update(msgbuf[:-6])
        if not hmac.compare_digest(h.digest()[:6], bytes(msgbuf[-6:])):
            return False
        tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = tlow + (thigh << 32)
        key = (msgbuf[-13], srcSystem, srcComponent)
        last = s.stream_timestamps.get(key)
        if last is not None and timestamp <= last:
            return False  # replayed or reordered
        if last is None and timestamp + 6000 * 1000 < s.timestamp:
            return False  # a new stream more than a minute behind us
        s.stream_timestamps[key] = timestamp
        s.timestamp = max(s.timestamp, timestamp)
        return True


def new_mavlink(sink: FrameSink | None, system_id: int, component_id: int) -> Codec:
    """A pymavlink codec that never raises on bad input (robust parsing)."""
    m = Codec(sink, srcSystem=system_id, srcComponent=component_id)
    m.robust_parsing = True
    return m


def drop_partial_frame(parser: mavlink.MAVLink) -> int:
    """Forget the bytes a parser holds of a frame not yet complete; the number dropped.

    Datagram links call it after each datagram: a datagram holds whole frames, so a frame
    cut off at its end will never be completed, and must not swallow the frames of the
    next datagram (from this sender or another). The parser's signing state stays."""
    n = len(parser.buf) - parser.buf_index
    if n == 0:  # pymavlink has reset itself (the common case: nothing to drop)
        return 0
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False
    return n


_V2_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


def _crc16(data: bytes) -> int:
    if mcrf4xx is not None:
        return mcrf4xx(data, 0xFFFF)
    return mavlink.x25crc(data).crc


def pack_unsigned(msg: mavlink.MAVLink_message, seq: int, system_id: int,
                  component_id: int) -> bytes:
    """An unsigned MAVLink 2 frame for ``msg``, byte-identical to pymavlink's, without its
    per-frame bookkeeping (the emulator's hot path; signed links use pymavlink itself)."""

    def frame(_mav, crc_extra: int, payload: bytes, force_mavlink1: bool = False) -> bytes:
        body = payload.rstrip(b"\x00") or b"\x00"
        mid = msg.get_msgId()
        head = _V2_HEADER.pack(0xFD, len(body), 0, 0, seq, system_id, component_id,
                               mid & 0xFFFF, mid >> 16)
        data = head + body
        return data + _CRC.pack(_crc16(data[1:] + bytes((crc_extra,))))

    msg._pack = frame
    return msg.pack(None)


class FieldPacker:
    """Unsigned MAVLink 2 frames of one message type straight from its field values (in
    the constructor's order, trailing extension fields optional), skipping pymavlink's
    message objects; byte-identical to ``MAVLink.send`` of ``cls(*values)``."""

    def __init__(self, cls: type) -> None:
        self.cls = cls
        self.msg_id: int = cls.id
        self.crc_extra = bytes((cls.crc_extra,))
        self.struct = cls.unpacker
        decl = list(cls.fieldnames)
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        types = dict(zip(decl, cls.fieldtypes, strict=True))
        self.plan = [(decl.index(name), lengths[name] if types[name] != "char" else 0)
                     for name in cls.ordered_fieldnames]
        self.defaults = [b"" if types[n] == "char" else [0] * lengths[n] if lengths[n] > 1
                         else 0 for n in decl]
        self.n_fields = len(decl)

    def frame(self, values: tuple, seq: int, system_id: int, component_id: int) -> bytes:
        if len(values) < self.n_fields:
            values = tuple(values) + tuple(self.defaults[len(values):])
        flat: list = []
        for i, n in self.plan:
            if n > 1:
                flat.extend(values[i])
            else:
                flat.append(values[i])
        body = self.struct.pack(*flat).rstrip(b"\x00") or b"\x00"
        mid = self.msg_id
        data = _V2_HEADER.pack(0xFD, len(body), 0, 0, seq, system_id, component_id,
                               mid & 0xFFFF, mid >> 16) + body
        return data + _CRC.pack(_crc16(data[1:] + self.crc_extra))


_PACKERS: dict[type, FieldPacker] = {}


def field_packer(cls: type) -> FieldPacker:
    """The cached FieldPacker of a pymavlink message class."""
    p = _PACKERS.get(cls)
    if p is None:
        p = _PACKERS[cls] = FieldPacker(cls)
    return p
