"""WiFi-style exchange with the team over UDP: poses and status, current targets,
viewpoints with gains and map deltas; HMAC-authenticated, replay-protected, held to a
bandwidth budget (see :mod:`fp_flight.comms.team` and :mod:`fp_flight.comms.wire`)."""

from fp_flight.comms.payloads import PeerStatus, PeerTarget
from fp_flight.comms.setup import agent_status, comms_for_mission
from fp_flight.comms.team import (
    CommsConfig,
    DeltaMerged,
    LinkStats,
    PeerKind,
    PeerMessage,
    PeerState,
    TeamComms,
)
from fp_flight.comms.wire import DropReason, MsgType, ReplayWindow, open_datagram, seal

__all__ = [
    "CommsConfig", "DeltaMerged", "DropReason", "LinkStats", "MsgType", "PeerKind",
    "PeerMessage", "PeerState", "PeerStatus", "PeerTarget", "ReplayWindow", "TeamComms",
    "agent_status", "comms_for_mission", "open_datagram", "seal",
]
