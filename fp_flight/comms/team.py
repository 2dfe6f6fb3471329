"""One drone's WiFi-style link to its team over UDP: poses/status, targets, viewpoints and
map deltas, authenticated with the team key, held to a bandwidth budget.

:class:`TeamComms` owns one non-blocking UDP socket bound to ``listen`` and unicasts to
every peer address (as a WiFi mesh node would to its neighbours). It never blocks and
never raises on traffic: call :meth:`TeamComms.poll` from the control tick; it receives
everything pending, merges peers' map deltas into the map, sends the status when due,
cuts and sends map deltas within the budget, and returns what arrived as
:class:`~fp_flight.comms.events.PeerMessage` objects.

It joins the parts: :mod:`~fp_flight.comms.endpoint` (the socket, sealing, admitting
authentic datagrams with :mod:`~fp_flight.comms.replay`), :mod:`~fp_flight.comms.peers`
(who the peers are, liveness), :mod:`~fp_flight.comms.delta_stream` (map deltas: cuts,
repair, merging), :mod:`~fp_flight.comms.chunks` (blobs to datagram-sized chunks and
back) and :mod:`~fp_flight.comms.stats` (per-link counters).

Budget: every byte sent (header, payload and tag; not UDP/IP headers) is taken from a
token bucket of ``budget_bytes_per_s`` with a depth of ``burst_s`` seconds. Status and
target messages are always sent and charged (the level may go negative); viewpoints and
map-delta chunks wait for tokens (viewpoints first, peers served round-robin).

Time: ``clock.now_ns()`` (ns since mission start) stamps every datagram; the team's clocks
need not agree (see :mod:`~fp_flight.comms.replay` for the ``max_age_s`` check).
Frames: world ENU metres; yaw in degrees from +x, counter-clockwise.
"""

from __future__ import annotations

import struct
from collections import Counter, deque
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from fp_flight.clock import NS_PER_S, Clock
from fp_flight.comms.budget import TokenBucket
from fp_flight.comms.chunks import Chunker, Reassembler
from fp_flight.comms.config import CommsConfig
from fp_flight.comms.delta_stream import DeltaStream
from fp_flight.comms.endpoint import Address, Endpoint
from fp_flight.comms.events import PeerKind, PeerMessage
from fp_flight.comms.keys import check_team_key
from fp_flight.comms.payloads import (
    BlobKind,
    PeerStatus,
    PeerTarget,
    decode_chunk,
    decode_status,
    decode_target,
    decode_viewpoints,
    encode_status,
    encode_target,
    encode_viewpoints,
)
from fp_flight.comms.peers import PeerState, Roster
from fp_flight.comms.stats import LinkCounters, PeerLinkStats, peer_label
from fp_flight.comms.wire import OVERHEAD, Datagram, DropReason, MsgType
from fp_flight.fp.merge import ViewpointSet
from fp_flight.perception.voxel_map import VoxelMap


class TeamComms:
    """See the module docstring. ``peers``: addresses to send to, either a list (peer ids
    are learned from authenticated datagrams: a peer's deltas go to the listed address its
    datagrams come from) or ``{id: address}``. ``map``: the drone's map (own layer id =
    ``drone_id``); None exchanges status, targets and viewpoints only. ``team_key``: at
    least 16 bytes (:func:`~fp_flight.comms.keys.check_team_key`; no default)."""

    def __init__(
        self,
        drone_id: int,
        team_key: bytes,
        listen: Address,
        peers: Sequence[Address] | Mapping[int, Address],
        clock: Clock,
        budget_bytes_per_s: float,
        map: VoxelMap | None = None,
        config: CommsConfig | None = None,
    ) -> None:
        self.id = int(drone_id)
        self.config = cfg = config or CommsConfig()
        self.clock = clock
        self.map = map
        if map is not None and map.source_id != self.id:
            raise ValueError(f"map source_id {map.source_id} != drone_id {self.id}")
        key = check_team_key(team_key)
        self._stats = LinkCounters()
        self._roster = Roster(self.id, peers, self._stats)
        self.peers: dict[int, PeerState] = self._roster.peers
        now = clock.now_ns()
        depth = max(budget_bytes_per_s * cfg.burst_s, 2.0 * cfg.max_datagram)
        self.bucket = TokenBucket(budget_bytes_per_s, depth, now)
        self.endpoint = Endpoint(self.id, key, listen, cfg, self._stats, self._roster.label_of)
        self._chunker = Chunker(cfg.chunk_data)
        self._reasm = Reassembler(int(cfg.reassembly_timeout_s * NS_PER_S))
        self._deltas = None if map is None else DeltaStream(map, cfg, self._chunker)
        self._status: PeerStatus | None = None
        self._next_status_ns = now
        self._vp_queue: deque[bytes] = deque()

    # ------------------------------------------------------------------ public API
    @property
    def address(self) -> Address:
        """The bound (host, port) of this drone's socket."""
        return self.endpoint.address

    @property
    def repaired_parts(self) -> int:
        """Map-delta parts sent again because a peer reported them missing."""
        return 0 if self._deltas is None else self._deltas.repaired_parts

    def close(self) -> None:
        self.endpoint.close()

    def __enter__(self) -> TeamComms:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def add_peer(self, address: Address, peer_id: int | None = None) -> None:
        """Also send to ``address`` (a peer bound after this link was made); with
        ``peer_id``, that peer's deltas go there."""
        self._roster.add(address, peer_id)

    def set_status(self, status: PeerStatus) -> None:
        """The status to send every ``status_period_s`` (``map_version`` and ``acks`` are
        filled in by the link)."""
        self._status = status

    def send_status(self, status: PeerStatus | None = None) -> None:
        """Send the status now (the given one becomes the current one)."""
        if status is not None:
            self._status = status
        if self._status is None:
            return
        now = self.clock.now_ns()
        partial = {} if self._deltas is None else self._deltas.partial(self.peers)
        s = replace(self._status, map_version=self.map.version if self.map is not None else 0,
                    acks={p.id: p.have for p in self.peers.values() if p.have > 0},
                    partial=partial)
        self._broadcast(MsgType.STATUS, encode_status(s), now)
        self._next_status_ns = now + int(self.config.status_period_s * NS_PER_S)

    def send_target(self, position: np.ndarray | None, yaw_deg: float = 0.0) -> None:
        """Tell every peer the current target (world m), or that there is none."""
        now = self.clock.now_ns()
        payload = encode_target(PeerTarget(None if position is None else
                                           np.asarray(position, float), float(yaw_deg)))
        self._broadcast(MsgType.TARGET, payload, now)

    def send_viewpoints(self, viewpoints: ViewpointSet) -> None:
        """Queue the viewpoints (the ``max_viewpoints`` of highest gain) for every peer,
        replacing any not yet sent; they go out within the budget, before map deltas."""
        v = viewpoints
        if len(v) > self.config.max_viewpoints:
            keep = np.sort(np.argsort(-np.asarray(v.gains), kind="stable")
                           [: self.config.max_viewpoints])
            v = ViewpointSet(np.asarray(v.positions)[keep], np.asarray(v.yaws)[keep],
                             np.asarray(v.gains)[keep], np.asarray(v.source)[keep])
        _, parts = self._chunker.split(BlobKind.VIEWPOINTS, [encode_viewpoints(v)], 0, 0)
        self._vp_queue = deque(parts[0])

    def poll(self) -> list[PeerMessage]:
        """Receive, merge, send what is due; returns what arrived. Never blocks."""
        now = self.clock.now_ns()
        out: list[PeerMessage] = []
        for d, addr in self.endpoint.receive(now):
            peer, restarted = self._roster.heard(d.sender, d.boot, addr, now, out)
            if restarted and self._deltas is not None:
                self._deltas.forget(peer.id)
            try:
                self._dispatch(peer, d, now, out)
            except (ValueError, struct.error):
                self._stats.drop(peer_label(d.sender), DropReason.BAD_PAYLOAD)
        for sender in self._reasm.expire(now):
            self._stats.drop(peer_label(sender), DropReason.INCOMPLETE)
        if self._deltas is not None:
            self._deltas.expire(now)
        self._roster.check_liveness(now, int(self.config.lost_after_s * NS_PER_S), out)
        if self._status is not None and now >= self._next_status_ns:
            self.send_status()
        if self._send_viewpoints(now) and self._deltas is not None:
            self._deltas.pump(self._roster.active(), now, self._send_chunk)
        return out

    def stats(self) -> list[PeerLinkStats]:
        """Per-link counters, sorted by label."""
        return self._stats.sorted()

    def log_records(self) -> list[dict[str, Any]]:
        """One ``/uav{i}/comms`` message per link (``messages.comms_link``)."""
        return self._stats.log_records()

    def dropped(self) -> Counter[str]:
        """Dropped datagrams (and incomplete blobs) by reason, over all links."""
        return self._stats.dropped()

    def lost_peers(self) -> list[int]:
        """Ids of peers heard once but not for ``lost_after_s``."""
        return self._roster.lost()

    # ------------------------------------------------------------------ internals
    def _dispatch(self, peer: PeerState, d: Datagram, now: int, out: list[PeerMessage]) -> None:
        """Use one admitted datagram from ``peer``; raises ``ValueError`` (or
        ``struct.error``) if its payload does not parse."""
        if d.type is MsgType.STATUS:
            s = decode_status(d.payload)
            peer.told_status(s, self.id)
            out.append(PeerMessage(sender=peer.id, kind=PeerKind.STATUS, stamp_ns=d.stamp_ns,
                                   received_ns=now, body=s))
        elif d.type is MsgType.TARGET:
            peer.target = decode_target(d.payload)
            out.append(PeerMessage(sender=peer.id, kind=PeerKind.TARGET, stamp_ns=d.stamp_ns,
                                   received_ns=now, body=peer.target))
        elif d.type is MsgType.CHUNK:
            head, data = decode_chunk(d.payload)
            part, evicted = self._reasm.add(peer.id, head, data, now)
            for sender in evicted:
                self._stats.drop(peer_label(sender), DropReason.INCOMPLETE)
            if part is None:
                return
            if head.kind is BlobKind.VIEWPOINTS:
                peer.viewpoints = decode_viewpoints(part)
                out.append(PeerMessage(sender=peer.id, kind=PeerKind.VIEWPOINTS,
                                       stamp_ns=d.stamp_ns, received_ns=now,
                                       body=peer.viewpoints))
            elif self._deltas is not None:
                merged, acked = self._deltas.merge(peer, head, part, now)
                if merged is None:
                    self._stats.drop(peer_label(peer.id), DropReason.BAD_DELTA)
                    return
                if acked:
                    self._next_status_ns = now  # acknowledge right away
                out.append(PeerMessage(sender=peer.id, kind=PeerKind.DELTA, stamp_ns=d.stamp_ns,
                                       received_ns=now, body=merged))

    def _broadcast(self, type_: MsgType, payload: bytes, now: int, charged: bool = True
                   ) -> None:
        """One sealed datagram (one sequence number) to every peer address, as a WiFi
        broadcast; charged to the budget per copy unless already paid for."""
        addrs = self._roster.addresses
        if charged:
            self.bucket.charge((len(payload) + OVERHEAD) * len(addrs), now)
        self.endpoint.transmit(addrs, type_, payload, now)

    def _send_chunk(self, addr: Address, payload: bytes, now: int) -> bool:
        """Send one chunk datagram to ``addr`` if the budget has the tokens (False: not
        sent)."""
        if not self.bucket.try_take(len(payload) + OVERHEAD, now):
            return False
        self.endpoint.transmit([addr], MsgType.CHUNK, payload, now)
        return True

    def _send_viewpoints(self, now: int) -> bool:
        """Broadcast the queued viewpoint chunks within the budget; False if some wait."""
        while self._vp_queue:
            chunk = self._vp_queue[0]
            need = (len(chunk) + OVERHEAD) * len(self._roster.addresses)
            if not self.bucket.try_take(need, now):
                return False
            self._broadcast(MsgType.CHUNK, chunk, now, charged=False)
            self._vp_queue.popleft()
        return True
