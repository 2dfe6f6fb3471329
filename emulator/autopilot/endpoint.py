"""The MAVLink endpoint of one vehicle: a parser per client link (a byte stream per TCP
connection; on a UDP socket, each datagram parsed on its own), MAVLink 2 signing, the
sorting of what arrives (bad data, wrong target: counted and dropped) and the queue of
outgoing frames.

Signing timestamps (10 us ticks since 2015-01-01) follow the vehicle clock from the
mission's Unix epoch, so lockstep and ``--speedup`` runs sign as a real vehicle would.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from emulator.autopilot.config import VehicleConfig
from emulator.autopilot.counters import Counters
from emulator.autopilot.mav import (
    SIGNING_EPOCH_UNIX_S,
    FrameSink,
    drop_partial_frame,
    field_packer,
    mavlink,
    new_mavlink,
    pack_unsigned,
    signing_secret,
)
from emulator.clock import NS_PER_S

M = mavlink


class Endpoint:
    """Bytes in, messages out, and messages in, frames out (``Vehicle.endpoint``).

    ``event(kind, text)`` reports what could not be packed; ``counters`` count the rest.
    """

    def __init__(self, config: VehicleConfig, clock, counters: Counters, epoch_unix_s: float,
                 event: Callable[[str, str], None]) -> None:
        self._config = config
        self._clock = clock
        self._counters = counters
        self._epoch_unix_s = epoch_unix_s
        self._event = event
        self._sink = FrameSink()
        self._mav = new_mavlink(self._sink, config.system_id, config.component_id)
        self._parsers: dict[int, M.MAVLink] = {}
        self._secret = signing_secret(config.signing_key) if config.signing_key else None
        if self._secret:
            self._mav.signing.secret_key = self._secret
            self._mav.signing.sign_outgoing = True
            self._mav.signing.link_id = 0
            self._mav.signing.timestamp = self._signing_ts()

    # -- in ----------------------------------------------------------------------------
    def parse(self, data: bytes, link: int) -> list[M.MAVLink_message] | tuple:
        """The messages in a chunk of a client's byte stream (``link``: the client's own
        parser; a frame may span chunks). A parser failure counts as malformed and yields
        nothing."""
        self._counters.rx_bytes += len(data)
        parser = self._parser(link)
        try:
            return parser.parse_buffer(data) or ()
        except Exception:  # noqa: BLE001 - robust parsing should not raise; never let it out
            self._counters.malformed += 1
            return ()

    def parse_datagram(self, data: bytes, link: int) -> list[M.MAVLink_message] | tuple:
        """The messages in one datagram, parsed on its own: a frame cut off at its end is
        dropped and counted (``truncated``), never completed by the next datagram. ``link``
        keeps the signing state (stream timestamps) shared by every sender on the link."""
        self._counters.rx_datagrams += 1
        msgs = self.parse(data, link)
        if drop_partial_frame(self._parser(link)):
            self._counters.truncated += 1
        return msgs

    def accept(self, m: M.MAVLink_message) -> bool:
        """Whether a parsed message is for this vehicle; bad data (junk, CRC, signature),
        unknown ids and other targets are counted and refused."""
        c = self._counters
        mid = m.get_msgId()
        if mid == M.MAVLINK_MSG_ID_BAD_DATA:
            reason = str(getattr(m, "reason", ""))
            if reason.startswith("Bad prefix"):
                c.junk_bytes += len(m.get_msgbuf())
            elif "CRC" in reason:
                c.bad_crc += 1
            elif "signature" in reason:
                buf = m.get_msgbuf()
                signed = len(buf) > 2 and buf[0] == 0xFD and buf[2] & 0x01
                if signed:
                    c.bad_signature += 1
                else:
                    c.unsigned_rejected += 1
            else:
                c.malformed += 1
            return False
        if mid == M.MAVLINK_MSG_ID_UNKNOWN:
            c.unknown_message += 1
            return False
        c.rx_messages += 1
        ts = getattr(m, "target_system", None)
        if ts is not None and ts not in (0, self._config.system_id):
            c.wrong_target += 1
            return False
        tc = getattr(m, "target_component", None)
        if tc is not None and tc not in (0, self._config.component_id):
            c.wrong_target += 1
            return False
        return True

    def forget(self, link: int) -> None:
        """Drop the parser of a client that went away."""
        self._parsers.pop(link, None)

    # -- out ---------------------------------------------------------------------------
    def send(self, msg: M.MAVLink_message) -> None:
        """Queue one message (signed when a key is set)."""
        mav = self._mav
        try:
            if self._secret:
                mav.send(msg)
                frame = self._sink.frames[-1]
            else:
                frame = pack_unsigned(msg, mav.seq, mav.srcSystem, mav.srcComponent)
                mav.seq = (mav.seq + 1) & 0xFF
                self._sink.frames.append(frame)
        except (struct.error, ValueError, TypeError) as err:  # a field out of its wire range
            self._counters.tx_errors += 1
            self._event("error", f"cannot pack {msg.get_type()}: {err}")
            return
        self._counters.tx_messages += 1
        self._counters.tx_bytes += len(frame)

    def send_fields(self, cls: type, values: tuple) -> None:
        """Queue a message given as class and field values (the telemetry fast path)."""
        if self._secret:
            self.send(cls(*values))
            return
        mav = self._mav
        try:
            frame = field_packer(cls).frame(values, mav.seq, mav.srcSystem, mav.srcComponent)
        except (struct.error, ValueError, TypeError) as err:
            self._counters.tx_errors += 1
            self._event("error", f"cannot pack {cls.__name__}: {err}")
            return
        mav.seq = (mav.seq + 1) & 0xFF
        self._sink.frames.append(frame)
        self._counters.tx_messages += 1
        self._counters.tx_bytes += len(frame)

    def drain(self) -> list[bytes]:
        """The queued frames, oldest first (the queue is emptied)."""
        return self._sink.drain()

    def advance_signing(self) -> None:
        """Move the outgoing signing timestamp up to the clock (it never goes back)."""
        if self._secret:
            self._mav.signing.timestamp = max(self._mav.signing.timestamp, self._signing_ts())

    # -- inside ------------------------------------------------------------------------
    def _signing_ts(self) -> int:
        unix = self._epoch_unix_s + self._clock.now_ns() / NS_PER_S
        return int((unix - SIGNING_EPOCH_UNIX_S) * 100_000)

    def _parser(self, link: int) -> M.MAVLink:
        parser = self._parsers.get(link)
        if parser is None:
            parser = self._parsers[link] = self._new_parser()
        return parser

    def _new_parser(self) -> M.MAVLink:
        p = new_mavlink(None, self._config.system_id, self._config.component_id)
        if self._secret:
            p.signing.secret_key = self._secret
            p.signing.timestamp = self._signing_ts()
            p.signing.allow_unsigned_callback = (
                lambda _mav, msg_id: msg_id == M.MAVLINK_MSG_ID_RADIO_STATUS)
        return p
