"""Tuning of a drone's team link (:class:`~fp_flight.comms.team.TeamComms`)."""

from __future__ import annotations

from dataclasses import dataclass

from fp_flight.comms.payloads import CHUNK_HEAD
from fp_flight.comms.wire import OVERHEAD


@dataclass(frozen=True)
class CommsConfig:
    """Tuning of :class:`~fp_flight.comms.team.TeamComms` (seconds, bytes)."""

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

    @property
    def chunk_data(self) -> int:
        """Bytes of blob data one chunk datagram carries (``max_datagram`` less the
        datagram overhead and the chunk header)."""
        return self.max_datagram - OVERHEAD - CHUNK_HEAD.size
