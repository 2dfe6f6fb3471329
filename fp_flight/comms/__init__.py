"""WiFi-style exchange with the team over UDP: poses and status, current targets,
viewpoints with gains and map deltas; HMAC-authenticated, replay-protected, held to a
bandwidth budget (see :mod:`fp_flight.comms.team`, which joins the other modules, and
:mod:`fp_flight.comms.wire`).

Use, from the control tick (never blocks)::

    key = team_key_from(args.team_key_file, os.environ)  # no default key (see keys.py)
    comms = comms_for_mission(mission, i, key, ("0.0.0.0", port), peer_addresses, clock, vmap)
    comms.set_status(agent_status(position, velocity, yaw_deg, phase, target, done))
    for m in comms.poll():          # receives, merges peers' deltas into vmap, sends
        if m.kind is PeerKind.LOST: ...   # m.sender's area is now uncovered
    comms.send_target(target, yaw_deg)   # when the plan changes
    comms.send_viewpoints(ViewpointSet(...))
    peers = [p for p in comms.peers.values() if p.alive]  # .status .target .viewpoints
    log: comms.log_records() -> /uav{i}/comms messages

``vmap`` must be the drone's VoxelMap with ``source_id == i``.
"""

from fp_flight.comms.config import CommsConfig
from fp_flight.comms.events import DeltaMerged, PeerKind, PeerMessage
from fp_flight.comms.keys import ENV_TEAM_KEY, MIN_KEY_BYTES, team_key_from
from fp_flight.comms.payloads import PeerStatus, PeerTarget
from fp_flight.comms.peers import PeerState
from fp_flight.comms.replay import ReplayWindow
from fp_flight.comms.setup import agent_status, comms_for_mission
from fp_flight.comms.stats import PeerLinkStats
from fp_flight.comms.team import TeamComms
from fp_flight.comms.wire import DropReason, MsgType, open_datagram, seal

__all__ = [
    "ENV_TEAM_KEY", "MIN_KEY_BYTES", "CommsConfig", "DeltaMerged", "DropReason", "MsgType",
    "PeerKind", "PeerLinkStats", "PeerMessage", "PeerState", "PeerStatus", "PeerTarget",
    "ReplayWindow", "TeamComms", "agent_status", "comms_for_mission", "open_datagram", "seal",
    "team_key_from",
]
