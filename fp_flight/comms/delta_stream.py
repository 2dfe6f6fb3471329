"""Map deltas between a drone and its peers: cutting, sending, repairing, merging.

Per peer, stop-and-wait with catch-up: the status a peer sends carries ``acks[i]``, the
version of drone i's map up to which the peer merged everything. Drone i sends that peer
``map.delta_since(acks[i])`` without the peer's own layer and without the blocks of
relayed layers the peer already has (a block of drone k's layer whose version is at most
the peer's ``acks[k]``: it has merged everything k had up to then), so layers are relayed
to peers out of k's range but not duplicated for peers in it; split into parts of at most
``blocks_per_part`` blocks (each a complete zstd-compressed
:class:`~fp_flight.perception.map_delta.MapDelta`, merged on arrival) and parts into
datagram-sized chunks. When all parts of a cut ``(base, cut]`` arrived and the receiver
already had ``base``, its ack becomes ``cut`` and it sends its status at once. A cut not
acknowledged within ``ack_timeout_s`` after its last chunk left is repaired or replaced:
if the peer's status lists the parts of that cut it received (``partial``), only the
missing parts are sent again (selective repeat, up to ``max_resends`` times); otherwise
the delta is cut again from the acknowledged version, so a peer that was out of range
catches up on everything it missed. Peers not heard for ``lost_after_s`` get no deltas
until they are heard again.

Chunks go out only when the budget has the tokens, peers served round-robin. Time: ns of
this drone's mission clock.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from fp_flight.clock import NS_PER_S
from fp_flight.comms.chunks import Chunker
from fp_flight.comms.config import CommsConfig
from fp_flight.comms.endpoint import Address
from fp_flight.comms.events import DeltaMerged
from fp_flight.comms.payloads import BlobKind, ChunkHead
from fp_flight.comms.peers import PeerState
from fp_flight.perception.map_delta import DeltaLayer, MapDelta
from fp_flight.perception.voxel_map import VoxelMap

SendChunk = Callable[[Address, bytes, int], bool]
"""``send(address, chunk payload, now)``: sent if the budget allowed (True)."""


@dataclass
class _CutIn:
    """The parts received so far of a peer's cut ``(base, cut]`` of ``n_parts`` parts."""

    base: int
    cut: int
    n_parts: int
    first_ns: int
    done: set[int] = field(default_factory=set)


class DeltaStream:
    """The map-delta exchange of ``map`` (own layer id = ``map.source_id``) with the
    peers; ``chunker`` numbers its blobs (shared with the viewpoints)."""

    def __init__(self, map: VoxelMap, config: CommsConfig, chunker: Chunker) -> None:
        self.map = map
        self.id = map.source_id
        self.config = config
        self._chunker = chunker
        self._cuts: dict[tuple[int, int], _CutIn] = {}  # (sender, blob id): parts received
        self._rr = 0
        self.repaired_parts = 0
        """Map-delta parts sent again because a peer reported them missing."""

    # ------------------------------------------------------------------ receiving
    def merge(self, peer: PeerState, head: ChunkHead, part: bytes, now: int
              ) -> tuple[DeltaMerged | None, bool]:
        """Merge a reassembled delta part from ``peer`` into the map. Returns what it
        merged (None: not a valid delta of this map, nothing merged) and whether ``peer``'s
        cut is now complete and acknowledged (``peer.have`` advanced: send the status)."""
        try:
            delta = MapDelta.from_bytes(part)
            new = self.map.merge(delta)
        except ValueError:
            return None, False
        key = (peer.id, head.blob_id)
        cut = self._cuts.get(key)
        if cut is None:
            cut = self._cuts[key] = _CutIn(base=head.base, cut=head.cut, n_parts=head.n_parts,
                                           first_ns=now)
        cut.done.add(head.part)
        acked = False
        if len(cut.done) >= cut.n_parts:
            del self._cuts[key]
            if cut.base <= peer.have < cut.cut:
                peer.have = cut.cut
                acked = True
        return DeltaMerged(blocks=delta.n_blocks, blocks_new=new, acked=peer.have), acked

    def partial(self, peers: Mapping[int, PeerState]
                ) -> dict[int, tuple[int, int, frozenset[int]]]:
        """Per peer, the newest cut that would advance our ack of it and is still missing
        parts: (blob id, number of parts, parts received), for our status."""
        partial: dict[int, tuple[int, int, frozenset[int]]] = {}
        for (sender, blob), cut in self._cuts.items():
            peer = peers.get(sender)
            if peer is not None and cut.base <= peer.have < cut.cut:
                old = partial.get(sender)
                if old is None or blob > old[0]:
                    partial[sender] = (blob, cut.n_parts, frozenset(cut.done))
        return partial

    def forget(self, sender: int) -> None:
        """Drop the parts received of ``sender``'s cuts (it restarted: its blob ids and
        versions start again)."""
        for key in [k for k in self._cuts if k[0] == sender]:
            del self._cuts[key]

    def expire(self, now: int) -> None:
        """Forget cuts first heard more than ``cut_keep_s`` ago."""
        limit = int(self.config.cut_keep_s * NS_PER_S)
        for key in [k for k, c in self._cuts.items() if now - c.first_ns > limit]:
            del self._cuts[key]

    # ------------------------------------------------------------------ sending
    def pump(self, active: list[PeerState], now: int, send: SendChunk) -> None:
        """Cut or repair what is due for the ``active`` peers, then send their queued
        chunks round-robin until the budget refuses one."""
        timeout = int(self.config.ack_timeout_s * NS_PER_S)
        for p in active:
            if p.queue:
                continue
            unacked = p.cut_version > p.acked and p.cut_drained_ns is not None
            if unacked and now - p.cut_drained_ns < timeout:
                continue
            if unacked and self._repair(p):
                continue
            if now >= p.next_cut_ns and self.map.version > p.acked:
                self._cut(p, now)
        busy = [p for p in active if p.queue]
        while busy:
            self._rr = (self._rr + 1) % len(busy)
            p = busy[self._rr]
            assert p.address is not None
            if not send(p.address, p.queue[0], now):
                return
            p.queue.popleft()
            if not p.queue:
                p.cut_drained_ns = now
                busy.remove(p)

    def _cut(self, peer: PeerState, now: int) -> None:
        """Queue ``map.delta_since(peer.acked)`` for ``peer`` (see the module docstring)."""
        delta = self.map.delta_since(peer.acked)
        b = self.config.blocks_per_part
        theirs = {} if peer.status is None else peer.status.acks
        pieces = []
        for la in delta.layers:
            if la.source == peer.id:
                continue
            coords, versions, values = la.coords, la.versions, la.values
            if la.source != self.id and theirs.get(la.source, 0) > 0:
                new = versions > theirs[la.source]
                coords, versions, values = coords[new], versions[new], values[new]
            pieces += [DeltaLayer(la.source, coords[s:s + b], versions[s:s + b],
                                  values[s:s + b]) for s in range(0, coords.shape[0], b)]
        groups: list[list[DeltaLayer]] = [[]]
        n = 0
        for piece in pieces:
            k = piece.coords.shape[0]
            if groups[-1] and n + k > b:
                groups.append([])
                n = 0
            groups[-1].append(piece)
            n += k
        parts = [MapDelta(delta.voxel, self.id, delta.sender_version, g)
                 .to_bytes(self.config.zstd_level) for g in groups]
        peer.cut_blob, peer.cut_parts = self._chunker.split(BlobKind.DELTA, parts, peer.acked,
                                                            delta.sender_version)
        for chunks in peer.cut_parts:
            peer.queue.extend(chunks)
        peer.resends = 0
        peer.cut_version = delta.sender_version
        peer.cut_drained_ns = None
        peer.next_cut_ns = now + int(self.config.delta_period_s * NS_PER_S)

    def _repair(self, peer: PeerState) -> bool:
        """Queue again the parts of the unacknowledged cut that the peer reports missing;
        False if it reports nothing of that cut or the resends are used up."""
        partial = None if peer.status is None else peer.status.partial.get(self.id)
        if (partial is None or partial[0] != peer.cut_blob or partial[1] != len(peer.cut_parts)
                or peer.resends >= self.config.max_resends):
            return False
        missing = [i for i in range(len(peer.cut_parts)) if i not in partial[2]]
        if not missing:
            return False
        for i in missing:
            peer.queue.extend(peer.cut_parts[i])
        peer.resends += 1
        self.repaired_parts += len(missing)
        peer.cut_drained_ns = None
        return True
