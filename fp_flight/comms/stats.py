"""Per-link counters of a drone's team link: bytes and datagrams each way, drops by reason.

A link is labelled ``uav{j}`` once peer j is known, by its ``host:port`` before (a listed
address not heard from yet), or :data:`UNAUTHENTICATED` for datagrams dropped before their
sender was known. Bytes are whole datagrams (header, payload and tag; not UDP/IP headers).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from fp_flight.comms.wire import DropReason
from fp_flight.logging import messages

UNAUTHENTICATED = "unauthenticated"
"""Link label of datagrams dropped before their sender was authenticated."""
TX_ERROR = "tx_error"
"""Counter of datagrams the socket refused to send (buffer full, unreachable)."""


def peer_label(peer_id: int) -> str:
    """The link label of peer ``peer_id``."""
    return f"uav{peer_id}"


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


class LinkCounters:
    """The :class:`PeerLinkStats` of every link, made on first use."""

    def __init__(self) -> None:
        self._stats: dict[str, PeerLinkStats] = {}

    def link(self, label: str) -> PeerLinkStats:
        """The counters of link ``label`` (new ones at zero if not seen yet)."""
        s = self._stats.get(label)
        if s is None:
            s = self._stats[label] = PeerLinkStats(label)
        return s

    def drop(self, label: str, reason: DropReason | str, n: int = 1) -> None:
        """Count ``n`` drops of ``reason`` on link ``label``."""
        key = reason.value if isinstance(reason, DropReason) else reason
        self.link(label).dropped[key] += n

    def adopt(self, old: str, new: str) -> None:
        """Fold the counters kept under an address into the peer's label once known."""
        s = self._stats.pop(old, None)
        if s is None:
            return
        link = self.link(new)
        link.bytes_tx += s.bytes_tx
        link.bytes_rx += s.bytes_rx
        link.packets_tx += s.packets_tx
        link.packets_rx += s.packets_rx
        link.dropped.update(s.dropped)

    def sorted(self) -> list[PeerLinkStats]:
        """Per-link counters, sorted by label."""
        return [self._stats[k] for k in sorted(self._stats)]

    def log_records(self) -> list[dict[str, Any]]:
        """One ``/uav{i}/comms`` message per link (``messages.comms_link``)."""
        return [messages.comms_link(**s.log_fields()) for s in self.sorted()]

    def dropped(self) -> Counter[str]:
        """Dropped datagrams (and incomplete blobs) by reason, over all links."""
        total: Counter[str] = Counter()
        for s in self._stats.values():
            total.update(s.dropped)
        return total
