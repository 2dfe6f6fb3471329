"""What a drone's team link reports from :meth:`~fp_flight.comms.team.TeamComms.poll`."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from fp_flight.comms.payloads import PeerStatus, PeerTarget
from fp_flight.fp.merge import ViewpointSet


class PeerKind(enum.Enum):
    """What a :class:`PeerMessage` reports."""

    STATUS = "status"
    TARGET = "target"
    VIEWPOINTS = "viewpoints"
    DELTA = "delta"  # a map-delta part was merged into the map
    JOINED = "joined"  # first authenticated datagram from this peer
    LOST = "lost"  # not heard for lost_after_s
    BACK = "back"  # heard again after LOST


@dataclass(frozen=True)
class DeltaMerged:
    """A merged map-delta part: ``blocks`` carried, ``blocks_new`` that were newer here;
    ``acked`` the peer's map version this drone now acknowledges."""

    blocks: int
    blocks_new: int
    acked: int


@dataclass(frozen=True)
class PeerMessage:
    """Something from peer ``sender``: ``stamp_ns`` the sender's clock when sent (for
    LOST/JOINED/BACK, this drone's clock), ``received_ns`` this drone's clock."""

    sender: int
    kind: PeerKind
    stamp_ns: int
    received_ns: int
    body: PeerStatus | PeerTarget | ViewpointSet | DeltaMerged | None = None
