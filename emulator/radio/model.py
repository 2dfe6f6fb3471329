"""The radio model: which datagrams between two drones get through, and when.

Decided from the TRUE positions (world ENU metres) the emulator passes in: a datagram from
drone i to drone j is dropped if their distance exceeds ``range_m`` (None: unlimited, the
paper's Fig. 6 uses 10, 20 and 30 m), else lost with probability ``loss``; a delivered
datagram occupies the link for ``len / bandwidth`` seconds (one queue per ordered pair
i -> j, first in first out), is dropped if it would wait more than ``max_queue_s`` for
the link, and arrives ``latency_s`` after it has been transmitted. Loss draws come from
one generator per link seeded with ``(seed, i, j)``, so a link's fate depends only on its
own traffic and the seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from emulator.clock import NS_PER_S


@dataclass(frozen=True)
class RadioModel:
    """Range (m or None), loss probability, latency (s), bandwidth (bytes/s per link)."""

    range_m: float | None = None
    loss: float = 0.0
    latency_s: float = 0.005
    bandwidth: float | None = 1_000_000.0
    max_queue_s: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.range_m is not None and not (self.range_m > 0 and math.isfinite(self.range_m)):
            raise ValueError(f"range_m must be a positive number of metres or None, "
                             f"got {self.range_m}")
        if not 0.0 <= self.loss <= 1.0:
            raise ValueError(f"loss must be in [0, 1], got {self.loss}")
        if not (self.latency_s >= 0 and math.isfinite(self.latency_s)):
            raise ValueError(f"latency_s must be >= 0, got {self.latency_s}")
        if self.bandwidth is not None and not self.bandwidth > 0:
            raise ValueError(f"bandwidth must be > 0 bytes/s or None, got {self.bandwidth}")
        if not self.max_queue_s >= 0:
            raise ValueError(f"max_queue_s must be >= 0, got {self.max_queue_s}")

    @classmethod
    def of(cls, range: float | str, loss: float = 0.0, latency: float = 0.005,
           bandwidth: float | None = 1_000_000.0, seed: int = 0) -> RadioModel:
        """From a mission's radio section (``range`` in metres or ``"unlimited"``,
        ``latency`` in s, ``bandwidth`` in bytes/s per link)."""
        if isinstance(range, str):
            if range != "unlimited":
                raise ValueError(f"range must be metres or 'unlimited', got {range!r}")
            range_m = None
        else:
            range_m = float(range)
        return cls(range_m, float(loss), float(latency), bandwidth, seed=int(seed))

    def in_range(self, a: np.ndarray | None, b: np.ndarray | None) -> bool:
        """Whether positions ``a`` and ``b`` (m) are within range (unknown: only if the
        range is unlimited)."""
        if self.range_m is None:
            return True
        if a is None or b is None:
            return False
        d = np.asarray(a, float) - np.asarray(b, float)
        dist = float(np.sqrt(d @ d))
        return math.isfinite(dist) and dist <= self.range_m

    def link_rng(self, src: int, dst: int) -> np.random.Generator:
        """The loss generator of link ``src -> dst``."""
        return np.random.default_rng([int(self.seed), int(src), int(dst)])

    def airtime_ns(self, n_bytes: int) -> int:
        """How long ``n_bytes`` occupy a link."""
        return 0 if self.bandwidth is None else int(n_bytes * NS_PER_S / self.bandwidth)
