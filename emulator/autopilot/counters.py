"""Counters of what a vehicle received, sent and dropped (shown in status lines, logged)."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass
class Counters:
    """Per-vehicle counts. Everything under "dropped" was discarded without effect."""

    rx_bytes: int = 0
    rx_datagrams: int = 0
    rx_messages: int = 0
    tx_messages: int = 0
    tx_bytes: int = 0
    tx_errors: int = 0
    commands: int = 0
    setpoints: int = 0
    # dropped / rejected
    junk_bytes: int = 0
    bad_crc: int = 0
    malformed: int = 0
    truncated: int = 0
    """Frames cut off at the end of a datagram (their bytes dropped with them)."""
    bad_signature: int = 0
    unsigned_rejected: int = 0
    unknown_message: int = 0
    wrong_target: int = 0
    out_of_range: int = 0
    unknown_param: int = 0
    unsupported_message: int = 0
    handler_errors: int = 0
    # behaviour
    setpoints_ignored: int = 0
    commands_denied: int = 0
    commands_unsupported: int = 0
    offboard_losses: int = 0
    guided_timeouts: int = 0

    DROPPED = ("bad_crc", "malformed", "truncated", "bad_signature", "unsigned_rejected",
               "unknown_message", "wrong_target", "out_of_range", "unknown_param", "handler_errors")

    @property
    def dropped(self) -> int:
        """Messages dropped as bad input (junk bytes not included; see ``junk_bytes``)."""
        return sum(getattr(self, k) for k in self.DROPPED)

    def as_dict(self) -> dict[str, int]:
        d = asdict(self)
        d["dropped"] = self.dropped
        return d
