"""One drone's WiFi-style link to its team over UDP: poses/status, targets, viewpoints and
map deltas, authenticated with the team key, held to a bandwidth budget.

:class:`TeamComms` owns one non-blocking UDP socket bound to ``listen`` and unicasts to
every peer address (as a WiFi mesh node would to its neighbours). It never blocks and
never raises on traffic: call :meth:`TeamComms.poll` from the control tick; it receives
everything pending, merges peers' map deltas into the map, sends the status when due,
cuts and sends map deltas within the budget, and returns what arrived as
:class:`PeerMessage` objects.

Map deltas (per peer, stop-and-wait with catch-up): the status a peer sends carries
``acks[i]``, the version of drone i's map up to which the peer merged everything. Drone i
sends that peer ``map.delta_since(acks[i])`` without the peer's own layer and without
the blocks of relayed layers the peer already has (a block of drone k's layer whose
version is at most the peer's ``acks[k]``: it has merged everything k had up to then), so
layers are relayed to peers out of k's range but not duplicated for peers in it; split into
parts of at most ``blocks_per_part`` blocks (each a complete zstd-compressed
:class:`~fp_flight.perception.map_delta.MapDelta`, merged on arrival) and parts into
datagram-sized chunks. When all parts of a cut ``(base, cut]`` arrived and the receiver
already had ``base``, its ack becomes ``cut`` and it sends its status at once. A cut not
acknowledged within ``ack_timeout_s`` after its last chunk left is repaired or replaced:
if the peer's status lists the parts of that cut it received (``partial``), only the
missing parts are sent again (selective repeat, up to ``max_resends`` times); otherwise
the delta is cut again from the acknowledged version, so a peer that was out of range
catches up on everything it missed. Peers not heard for ``lost_after_s`` get no deltas
until they are heard again.

Budget: every byte sent (header, payload and tag; not UDP/IP headers) is taken from a
token bucket of ``budget_bytes_per_s`` with a depth of ``burst_s`` seconds. Status and
target messages are always sent and charged (the level may go negative); viewpoints and
map-delta chunks wait for tokens (viewpoints first, peers served round-robin).

Time: ``clock.now_ns()`` (ns since mission start) stamps every datagram. The team's
clocks need not agree (each ``fp-flight fly`` process starts its own): per sender the
link keeps the smallest ``receive time - stamp`` seen (clock offset plus the fastest
delivery) and drops as ``too_old`` a datagram that arrives more than ``max_age_s`` later
than that (a delayed or held-back replay; None disables).
Frames: world ENU metres; yaw in degrees from +x, counter-clockwise.
"""

from __future__ import annotations

import enum
import socket
import struct
from collections import Counter, deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from fp_flight.clock import NS_PER_S, Clock
from fp_flight.comms.budget import TokenBucket
from fp_flight.comms.payloads import (
    CHUNK_HEAD,
    BlobKind,
    ChunkHead,
    PeerStatus,
    PeerTarget,
    decode_chunk,
    decode_status,
    decode_target,
    decode_viewpoints,
    encode_chunk,
    encode_status,
    encode_target,
    encode_viewpoints,
)
from fp_flight.comms.reassembly import Reassembler
from fp_flight.comms.wire import (
    OVERHEAD,
    Datagram,
    DropReason,
    MsgType,
    ReplayWindow,
    open_datagram,
    seal,
    team_key_bytes,
)
from fp_flight.fp.merge import ViewpointSet
from fp_flight.logging import messages
from fp_flight.perception.map_delta import DeltaLayer, MapDelta
from fp_flight.perception.voxel_map import VoxelMap

Address = tuple[str, int]
UNAUTHENTICATED = "unauthenticated"
"""Link label of datagrams dropped before their sender was authenticated."""
TX_ERROR = "tx_error"
"""Counter of datagrams the socket refused to send (buffer full, unreachable)."""


@dataclass(frozen=True)
class CommsConfig:
    """Tuning of :class:`TeamComms` (seconds, bytes)."""

    status_period_s: float = 0.2
    delta_period_s: float = 1.0
    ack_timeout_s: float = 1.0
    lost_after_s: float = 3.0
    max_age_s: float | None = 2.0
    reassembly_timeout_s: float = 3.0
    cut_keep_s: float = 10.0
    max_resends: int = 3
    max_datagram: int = 1400
    blocks_per_part: int = 64
    max_viewpoints: int = 300
    burst_s: float = 0.25
    replay_window: int = 1024
    max_rx_per_poll: int = 4096
    rcvbuf: int = 1 << 21
    zstd_level: int = 3

    def __post_init__(self) -> None:
        if self.max_datagram < OVERHEAD + CHUNK_HEAD.size + 64 or self.max_datagram > 65000:
            raise ValueError(f"max_datagram {self.max_datagram} out of range")
        if self.blocks_per_part < 1 or self.max_viewpoints < 1:
            raise ValueError("blocks_per_part and max_viewpoints must be >= 1")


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


@dataclass
class PeerLinkStats:
    """Cumulative counters of one link (peer label ``uav{j}``, an address for peers not
    yet heard, or ``unauthenticated``); ``dropped`` by reason."""

    peer: str
    bytes_tx: int = 0
    bytes_rx: int = 0
    packets_tx: int = 0
    packets_rx: int = 0
    dropped: Counter[str] = field(default_factory=Counter)

    def log_fields(self) -> dict[str, Any]:
        """``messages.comms_link`` arguments; ``reason`` lists the counts by reason."""
        reason = " ".join(f"{k}={v}" for k, v in sorted(self.dropped.items()))
        return {"peer": self.peer, "bytes_tx": self.bytes_tx, "bytes_rx": self.bytes_rx,
                "packets_tx": self.packets_tx, "packets_rx": self.packets_rx,
                "dropped": sum(self.dropped.values()), "reason": reason}


@dataclass
class PeerState:
    """What this drone knows of peer ``id``. ``acked``: version of OUR map the peer has
    merged; ``have``: version of THEIR map we have merged (sent back in our status)."""

    id: int
    address: Address | None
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


@dataclass
class _CutIn:
    base: int
    cut: int
    n_parts: int
    first_ns: int
    done: set[int] = field(default_factory=set)


class TeamComms:
    """See the module docstring. ``peers``: addresses to send to, either a list (peer ids
    are learned from authenticated datagrams: a peer's deltas go to the listed address its
    datagrams come from) or ``{id: address}``. ``map``: the drone's map (own layer id =
    ``drone_id``); None exchanges status, targets and viewpoints only."""

    def __init__(
        self,
        drone_id: int,
        team_key: bytes | str,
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
        self._key = team_key_bytes(team_key)
        self._fixed = isinstance(peers, Mapping)
        self.peers: dict[int, PeerState] = {}
        if isinstance(peers, Mapping):
            self._addresses = [_addr(a) for a in peers.values()]
            for pid, a in peers.items():
                if int(pid) != self.id:
                    self.peers[int(pid)] = PeerState(int(pid), _addr(a))
        else:
            self._addresses = [_addr(a) for a in peers]
        now = clock.now_ns()
        depth = max(budget_bytes_per_s * cfg.burst_s, 2.0 * cfg.max_datagram)
        self.bucket = TokenBucket(budget_bytes_per_s, depth, now)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, cfg.rcvbuf)
            self._sock.bind(listen)
        except OSError:
            self._sock.close()
            raise
        self._sock.setblocking(False)
        self._seq = 0
        self._blob_id = 0
        self._windows: dict[int, ReplayWindow] = {}
        self._fastest: dict[int, int] = {}  # per sender, min(receive time - stamp), ns
        self._reasm = Reassembler(int(cfg.reassembly_timeout_s * NS_PER_S))
        self._cuts: dict[tuple[int, int], _CutIn] = {}
        self._stats: dict[str, PeerLinkStats] = {}
        self._status: PeerStatus | None = None
        self._next_status_ns = now
        self._vp_queue: deque[bytes] = deque()
        self._rr = 0
        self._chunk_data = cfg.max_datagram - OVERHEAD - CHUNK_HEAD.size
        self.repaired_parts = 0
        """Map-delta parts sent again because a peer reported them missing."""

    # ------------------------------------------------------------------ public API
    @property
    def address(self) -> Address:
        """The bound (host, port) of this drone's socket."""
        host, port = self._sock.getsockname()[:2]
        return host, port

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> TeamComms:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def add_peer(self, address: Address, peer_id: int | None = None) -> None:
        """Also send to ``address`` (a peer bound after this link was made); with
        ``peer_id``, that peer's deltas go there."""
        a = _addr(address)
        if a not in self._addresses:
            self._addresses.append(a)
        if peer_id is not None and int(peer_id) != self.id:
            peer = self.peers.get(int(peer_id))
            if peer is None:
                self.peers[int(peer_id)] = PeerState(int(peer_id), a)
            else:
                peer.address = a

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
        partial = {}
        for (sender, blob), cut in self._cuts.items():
            peer = self.peers.get(sender)
            if peer is not None and cut.base <= peer.have < cut.cut:
                old = partial.get(sender)
                if old is None or blob > old[0]:
                    partial[sender] = (blob, cut.n_parts, frozenset(cut.done))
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
        _, parts = self._chunks(BlobKind.VIEWPOINTS, [encode_viewpoints(v)], 0, 0)
        self._vp_queue = deque(parts[0])

    def poll(self) -> list[PeerMessage]:
        """Receive, merge, send what is due; returns what arrived. Never blocks."""
        now = self.clock.now_ns()
        out: list[PeerMessage] = []
        for _ in range(self.config.max_rx_per_poll):
            try:
                data, addr = self._sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ICMP port unreachable reported on a later call
                continue
            self._receive(data, _addr(addr), now, out)
        self._expire(now)
        self._liveness(now, out)
        if self._status is not None and now >= self._next_status_ns:
            self.send_status()
        self._pump(now)
        return out

    def stats(self) -> list[PeerLinkStats]:
        """Per-link counters, sorted by label."""
        return [self._stats[k] for k in sorted(self._stats)]

    def log_records(self) -> list[dict[str, Any]]:
        """One ``/uav{i}/comms`` message per link (``messages.comms_link``)."""
        return [messages.comms_link(**s.log_fields()) for s in self.stats()]

    def dropped(self) -> Counter[str]:
        """Dropped datagrams (and incomplete blobs) by reason, over all links."""
        total: Counter[str] = Counter()
        for s in self._stats.values():
            total.update(s.dropped)
        return total

    def lost_peers(self) -> list[int]:
        """Ids of peers heard once but not for ``lost_after_s``."""
        return sorted(p.id for p in self.peers.values()
                      if p.last_heard_ns is not None and not p.alive)

    # ------------------------------------------------------------------ receiving
    def _link(self, label: str) -> PeerLinkStats:
        s = self._stats.get(label)
        if s is None:
            s = self._stats[label] = PeerLinkStats(label)
        return s

    def _drop(self, label: str, reason: DropReason | str, n: int = 1) -> None:
        key = reason.value if isinstance(reason, DropReason) else reason
        self._link(label).dropped[key] += n

    def _receive(self, data: bytes, addr: Address, now: int, out: list[PeerMessage]) -> None:
        d = open_datagram(self._key, data)
        if isinstance(d, DropReason):
            self._drop(UNAUTHENTICATED, d)
            return
        label = f"uav{d.sender}"
        if d.sender == self.id:
            self._drop(label, DropReason.SELF)
            return
        age = self.config.max_age_s
        lag = now - d.stamp_ns
        fastest = self._fastest.get(d.sender)
        if fastest is None or lag < fastest:
            fastest = self._fastest[d.sender] = lag
        if age is not None and lag - fastest > age * NS_PER_S:
            self._drop(label, DropReason.TOO_OLD)
            return
        window = self._windows.get(d.sender)
        if window is None:
            window = self._windows[d.sender] = ReplayWindow(self.config.replay_window)
        if not window.accept(d.seq):
            self._drop(label, DropReason.REPLAY)
            return
        link = self._link(label)
        link.packets_rx += 1
        link.bytes_rx += len(data)
        peer = self._heard(d.sender, addr, now, out)
        try:
            self._dispatch(peer, d, now, out)
        except (ValueError, struct.error):
            self._drop(label, DropReason.BAD_PAYLOAD)

    def _heard(self, sender: int, addr: Address, now: int, out: list[PeerMessage]) -> PeerState:
        peer = self.peers.get(sender)
        if peer is None:
            peer = self.peers[sender] = PeerState(sender, None)
        if not self._fixed and peer.address != addr and addr in self._addresses:
            peer.address = addr
            self._adopt_stats(f"{addr[0]}:{addr[1]}", f"uav{sender}")
        if not peer.alive:
            kind = PeerKind.JOINED if peer.last_heard_ns is None else PeerKind.BACK
            out.append(PeerMessage(sender, kind, now, now))
            peer.alive = True
        peer.last_heard_ns = now
        return peer

    def _adopt_stats(self, old: str, new: str) -> None:
        """Fold the counters kept under an address into the peer's label once known."""
        s = self._stats.pop(old, None)
        if s is None:
            return
        link = self._link(new)
        link.bytes_tx += s.bytes_tx
        link.bytes_rx += s.bytes_rx
        link.packets_tx += s.packets_tx
        link.packets_rx += s.packets_rx
        link.dropped.update(s.dropped)

    def _dispatch(self, peer: PeerState, d: Datagram, now: int, out: list[PeerMessage]) -> None:
        if d.type is MsgType.STATUS:
            s = decode_status(d.payload)
            peer.status = s
            peer.acked = max(peer.acked, s.acks.get(self.id, 0))
            if peer.acked >= peer.cut_version:
                peer.cut_parts = []
            out.append(PeerMessage(peer.id, PeerKind.STATUS, d.stamp_ns, now, s))
        elif d.type is MsgType.TARGET:
            peer.target = decode_target(d.payload)
            out.append(PeerMessage(peer.id, PeerKind.TARGET, d.stamp_ns, now, peer.target))
        elif d.type is MsgType.CHUNK:
            head, data = decode_chunk(d.payload)
            part, evicted = self._reasm.add(peer.id, head, data, now)
            for sender in evicted:
                self._drop(f"uav{sender}", DropReason.INCOMPLETE)
            if part is None:
                return
            if head.kind is BlobKind.VIEWPOINTS:
                peer.viewpoints = decode_viewpoints(part)
                out.append(PeerMessage(peer.id, PeerKind.VIEWPOINTS, d.stamp_ns, now,
                                       peer.viewpoints))
            else:
                self._delta_part(peer, head, part, d.stamp_ns, now, out)

    def _delta_part(self, peer: PeerState, head: ChunkHead, part: bytes, stamp: int, now: int,
                    out: list[PeerMessage]) -> None:
        if self.map is None:
            return
        try:
            delta = MapDelta.from_bytes(part)
            new = self.map.merge(delta)
        except ValueError:
            self._drop(f"uav{peer.id}", DropReason.BAD_DELTA)
            return
        key = (peer.id, head.blob_id)
        cut = self._cuts.get(key)
        if cut is None:
            cut = self._cuts[key] = _CutIn(head.base, head.cut, head.n_parts, now)
        cut.done.add(head.part)
        if len(cut.done) >= cut.n_parts:
            del self._cuts[key]
            if cut.base <= peer.have < cut.cut:
                peer.have = cut.cut
                self._next_status_ns = now  # acknowledge right away
        out.append(PeerMessage(peer.id, PeerKind.DELTA, stamp, now,
                               DeltaMerged(delta.n_blocks, new, peer.have)))

    def _expire(self, now: int) -> None:
        for sender in self._reasm.expire(now):
            self._drop(f"uav{sender}", DropReason.INCOMPLETE)
        limit = int(self.config.cut_keep_s * NS_PER_S)
        for key in [k for k, c in self._cuts.items() if now - c.first_ns > limit]:
            del self._cuts[key]

    def _liveness(self, now: int, out: list[PeerMessage]) -> None:
        limit = int(self.config.lost_after_s * NS_PER_S)
        for p in self.peers.values():
            if p.alive and p.last_heard_ns is not None and now - p.last_heard_ns > limit:
                p.alive = False
                p.queue.clear()
                p.cut_parts = []
                p.cut_drained_ns = None
                out.append(PeerMessage(p.id, PeerKind.LOST, now, now))

    # ------------------------------------------------------------------ sending
    def _label_of(self, addr: Address) -> str:
        for p in self.peers.values():
            if p.address == addr:
                return f"uav{p.id}"
        return f"{addr[0]}:{addr[1]}"

    def _send(self, addr: Address, type_: MsgType, payload: bytes, now: int) -> bool:
        """Send one datagram if the budget has the tokens (False: not sent)."""
        if not self.bucket.try_take(len(payload) + OVERHEAD, now):
            return False
        self._transmit([addr], type_, payload, now)
        return True

    def _broadcast(self, type_: MsgType, payload: bytes, now: int, charged: bool = True
                   ) -> None:
        """One sealed datagram (one sequence number) to every peer address, as a WiFi
        broadcast; charged to the budget per copy unless already paid for."""
        if charged:
            self.bucket.charge((len(payload) + OVERHEAD) * len(self._addresses), now)
        self._transmit(self._addresses, type_, payload, now)

    def _transmit(self, addrs: list[Address], type_: MsgType, payload: bytes, now: int
                  ) -> None:
        """Seal once and send to ``addrs`` (no budget); socket refusals are counted."""
        self._seq += 1
        data = seal(self._key, type_, self.id, self._seq, now, payload)
        for addr in addrs:
            link = self._link(self._label_of(addr))
            try:
                self._sock.sendto(data, addr)
            except OSError:  # buffer full, unreachable, bad address: counted, never raised
                link.dropped[TX_ERROR] += 1
                continue
            link.packets_tx += 1
            link.bytes_tx += len(data)

    def _chunks(self, kind: BlobKind, parts: list[bytes], base: int, cut: int
                ) -> tuple[int, list[list[bytes]]]:
        """A new blob id and the chunk payloads of each part."""
        self._blob_id = (self._blob_id + 1) & 0xFFFFFFFF
        out = []
        size = self._chunk_data
        for i, blob in enumerate(parts):
            count = max(1, -(-len(blob) // size))
            out.append([encode_chunk(ChunkHead(kind, self._blob_id, i, len(parts), j, count,
                                               base, cut), blob[j * size:(j + 1) * size])
                        for j in range(count)])
        return self._blob_id, out

    def _cut(self, peer: PeerState, now: int) -> None:
        """Queue ``map.delta_since(peer.acked)`` for ``peer`` (see the module docstring)."""
        assert self.map is not None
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
        peer.cut_blob, peer.cut_parts = self._chunks(BlobKind.DELTA, parts, peer.acked,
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

    def _pump(self, now: int) -> None:
        while self._vp_queue:
            chunk = self._vp_queue[0]
            need = (len(chunk) + OVERHEAD) * len(self._addresses)
            if not self.bucket.try_take(need, now):
                return
            self._broadcast(MsgType.CHUNK, chunk, now, charged=False)
            self._vp_queue.popleft()
        if self.map is None:
            return
        timeout = int(self.config.ack_timeout_s * NS_PER_S)
        active = [p for p in self.peers.values() if p.alive and p.address is not None]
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
            if not self._send(p.address, MsgType.CHUNK, p.queue[0], now):
                return
            p.queue.popleft()
            if not p.queue:
                p.cut_drained_ns = now
                busy.remove(p)


def _addr(a: Sequence[Any]) -> Address:
    return str(a[0]), int(a[1])
