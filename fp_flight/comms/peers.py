"""The peers of a drone's team link: where to send, what each has told us, whether it is
alive (heard within ``lost_after_s``), and how far each side has merged the other's map.

Peers are listed either by address only (their ids are learned from authenticated
datagrams: a peer's deltas go to the listed address its datagrams come from) or as
``{id: address}`` (fixed). A peer heard with a new boot id (its process restarted, see
:mod:`~fp_flight.comms.replay`) starts afresh: its target is forgotten, and both map
streams restart from version 0 (it has none of our map; its new map versions count from
the start). Time: ns of this drone's mission clock.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from fp_flight.comms.endpoint import Address, as_address
from fp_flight.comms.events import PeerKind, PeerMessage
from fp_flight.comms.payloads import PeerStatus, PeerTarget
from fp_flight.comms.stats import LinkCounters, peer_label
from fp_flight.fp.merge import ViewpointSet


@dataclass
class PeerState:
    """What this drone knows of peer ``id``. ``acked``: version of OUR map the peer has
    merged; ``have``: version of THEIR map we have merged (sent back in our status).
    The ``cut_*`` fields, ``resends``, ``next_cut_ns`` and ``queue`` (chunks waiting to
    go) are the map-delta stream to this peer (:mod:`fp_flight.comms.delta_stream`);
    ``boot`` the peer's boot id last heard."""

    id: int
    address: Address | None
    boot: int | None = None
    last_heard_ns: int | None = None
    alive: bool = False
    status: PeerStatus | None = None
    target: PeerTarget | None = None
    viewpoints: ViewpointSet | None = None
    acked: int = 0
    have: int = 0
    cut_version: int = 0
    cut_blob: int = 0
    cut_parts: list[list[bytes]] = field(default_factory=list)
    resends: int = 0
    cut_drained_ns: int | None = None
    next_cut_ns: int = 0
    queue: deque[bytes] = field(default_factory=deque)

    def told_status(self, status: PeerStatus, own_id: int) -> None:
        """Take the peer's status: its ack of our map (``acks[own_id]``) never goes back;
        a cut it has acknowledged is no longer kept for repair."""
        self.status = status
        self.acked = max(self.acked, status.acks.get(own_id, 0))
        if self.acked >= self.cut_version:
            self.cut_parts = []

    def lose(self) -> None:
        """Not heard for too long: nothing waits to be sent or repaired."""
        self.alive = False
        self.queue.clear()
        self.cut_parts = []
        self.cut_drained_ns = None

    def restart(self, boot: int) -> None:
        """The peer's process restarted (new ``boot``): lost, and nothing merged either
        way (see the module docstring)."""
        self.lose()
        self.boot = boot
        self.target = None
        self.acked = self.have = self.cut_version = 0
        self.next_cut_ns = 0


class Roster:
    """The peers of drone ``own_id`` (see the module docstring): ``peers`` by id and
    ``addresses``, every address a broadcast goes to."""

    def __init__(self, own_id: int, peers: Sequence[Address] | Mapping[int, Address],
                 stats: LinkCounters) -> None:
        self.own_id = own_id
        self._stats = stats
        self.fixed = isinstance(peers, Mapping)
        self.peers: dict[int, PeerState] = {}
        if isinstance(peers, Mapping):
            self.addresses = [as_address(a) for a in peers.values()]
            for pid, a in peers.items():
                if int(pid) != own_id:
                    self.peers[int(pid)] = PeerState(id=int(pid), address=as_address(a))
        else:
            self.addresses = [as_address(a) for a in peers]

    def add(self, address: Address, peer_id: int | None = None) -> None:
        """Also send to ``address``; with ``peer_id``, that peer's deltas go there."""
        a = as_address(address)
        if a not in self.addresses:
            self.addresses.append(a)
        if peer_id is not None and int(peer_id) != self.own_id:
            peer = self.peers.get(int(peer_id))
            if peer is None:
                self.peers[int(peer_id)] = PeerState(id=int(peer_id), address=a)
            else:
                peer.address = a

    def label_of(self, addr: Address) -> str:
        """The link label of ``addr``: its peer's, else ``host:port``."""
        for p in self.peers.values():
            if p.address == addr:
                return peer_label(p.id)
        return f"{addr[0]}:{addr[1]}"

    def heard(self, sender: int, boot: int, addr: Address, now: int, out: list[PeerMessage]
              ) -> tuple[PeerState, bool]:
        """Peer ``sender`` (boot id ``boot``) was heard from ``addr``: learn its address (if
        listed and not fixed; the counters kept under the address move to the peer),
        report it JOINED or BACK in ``out`` if it was not alive. Returns the peer and
        whether it restarted (a new boot: :meth:`PeerState.restart`)."""
        peer = self.peers.get(sender)
        if peer is None:
            peer = self.peers[sender] = PeerState(id=sender, address=None)
        restarted = peer.boot is not None and peer.boot != boot
        if restarted:
            peer.restart(boot)
        peer.boot = boot
        if not self.fixed and peer.address != addr and addr in self.addresses:
            peer.address = addr
            self._stats.adopt(f"{addr[0]}:{addr[1]}", peer_label(sender))
        if not peer.alive:
            kind = PeerKind.JOINED if peer.last_heard_ns is None else PeerKind.BACK
            out.append(PeerMessage(sender=sender, kind=kind, stamp_ns=now, received_ns=now))
            peer.alive = True
        peer.last_heard_ns = now
        return peer, restarted

    def check_liveness(self, now: int, lost_after_ns: int, out: list[PeerMessage]) -> None:
        """Report LOST in ``out`` the alive peers not heard for ``lost_after_ns``."""
        for p in self.peers.values():
            if p.alive and p.last_heard_ns is not None and now - p.last_heard_ns > lost_after_ns:
                p.lose()
                out.append(PeerMessage(sender=p.id, kind=PeerKind.LOST, stamp_ns=now,
                                       received_ns=now))

    def active(self) -> list[PeerState]:
        """Alive peers with a known address (the ones map deltas go to)."""
        return [p for p in self.peers.values() if p.alive and p.address is not None]

    def lost(self) -> list[int]:
        """Ids of peers heard once but not for ``lost_after_s``."""
        return sorted(p.id for p in self.peers.values()
                      if p.last_heard_ns is not None and not p.alive)
