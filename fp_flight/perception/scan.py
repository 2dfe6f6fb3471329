"""One LiDAR (or depth camera) scan as the onboard pipeline receives it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Scan:
    """A scan in the sensor frame.

    ``stamp_ns``: mission time of the scan start (ns). ``points``: (N, 3) float32, metres,
    sensor frame (x forward, y left, z up). ``times``: (N,) float32, seconds since
    ``stamp_ns`` for every point (the sweep of a 10 Hz LiDAR spans 0..0.1 s); used for
    deskewing. ``sensor_id``: the drone index it belongs to.
    """

    stamp_ns: int
    points: np.ndarray
    times: np.ndarray
    sensor_id: int = 0

    def __post_init__(self) -> None:
        if self.points.ndim != 2 or self.points.shape[1] != 3:
            raise ValueError(f"Scan.points must be (N, 3), got {self.points.shape}")
        if self.times.shape != (self.points.shape[0],):
            raise ValueError(
                f"Scan.times must be ({self.points.shape[0]},), got {self.times.shape}"
            )

    def __len__(self) -> int:
        return int(self.points.shape[0])
