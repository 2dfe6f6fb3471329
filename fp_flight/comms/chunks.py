"""Chunked blobs (map-delta parts, viewpoint sets): cutting them into datagram-sized
chunks and reassembling them from datagrams.

A blob is one or more parts; each part is sent as ``count`` chunks. A part is complete
when all its chunks arrived; parts that stay incomplete for ``timeout_ns`` (or are pushed
out by ``max_pending`` newer ones of the same sender) are dropped and reported, so a lost
chunk never leaks memory or blocks later blobs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from fp_flight.comms.payloads import BlobKind, ChunkHead, encode_chunk


class Chunker:
    """Cuts blobs into chunk payloads of at most ``data_bytes`` bytes of data each and
    numbers the blobs (u32, wrapping; one counter for all kinds)."""

    def __init__(self, data_bytes: int) -> None:
        self.data_bytes = int(data_bytes)
        self._blob_id = 0

    def split(self, kind: BlobKind, parts: list[bytes], base: int, cut: int
              ) -> tuple[int, list[list[bytes]]]:
        """A new blob id and the chunk payloads of each part (``base``, ``cut``: the map
        versions a delta spans, 0 for other kinds)."""
        self._blob_id = (self._blob_id + 1) & 0xFFFFFFFF
        out = []
        size = self.data_bytes
        for i, blob in enumerate(parts):
            count = max(1, -(-len(blob) // size))
            out.append([encode_chunk(ChunkHead(kind=kind, blob_id=self._blob_id, part=i,
                                               n_parts=len(parts), index=j, count=count,
                                               base=base, cut=cut),
                                     blob[j * size:(j + 1) * size])
                        for j in range(count)])
        return self._blob_id, out


@dataclass
class _Partial:
    count: int
    first_ns: int
    chunks: dict[int, bytes] = field(default_factory=dict)


PartKey = tuple[int, BlobKind, int, int]
"""(sender, kind, blob id, part)."""


class Reassembler:
    """Collects chunks per (sender, kind, blob id, part)."""

    def __init__(self, timeout_ns: int, max_pending: int = 256) -> None:
        self.timeout_ns = int(timeout_ns)
        self.max_pending = int(max_pending)
        self._partial: dict[PartKey, _Partial] = {}

    def __len__(self) -> int:
        return len(self._partial)

    def add(self, sender: int, head: ChunkHead, data: bytes, now_ns: int
            ) -> tuple[bytes | None, list[int]]:
        """Add one chunk. Returns (the part's bytes if now complete, senders of the parts
        evicted to make room). Raises ``ValueError`` if the chunk contradicts earlier
        chunks of its part (another chunk count)."""
        key = (sender, head.kind, head.blob_id, head.part)
        evicted: list[int] = []
        p = self._partial.get(key)
        if p is None:
            if head.count == 1:
                return data, evicted
            mine = [k for k in self._partial if k[0] == sender]
            while len(mine) >= self.max_pending:
                oldest = min(mine, key=lambda k: self._partial[k].first_ns)
                del self._partial[oldest]
                mine.remove(oldest)
                evicted.append(sender)
            p = self._partial[key] = _Partial(head.count, now_ns)
        elif p.count != head.count:
            raise ValueError("chunk count differs from earlier chunks of its part")
        p.chunks[head.index] = data
        if len(p.chunks) < p.count:
            return None, evicted
        del self._partial[key]
        return b"".join(p.chunks[i] for i in range(p.count)), evicted

    def expire(self, now_ns: int) -> list[int]:
        """Drop parts older than the timeout; returns their senders (one per part)."""
        old = [k for k, p in self._partial.items() if now_ns - p.first_ns > self.timeout_ns]
        for k in old:
            del self._partial[k]
        return [k[0] for k in old]
