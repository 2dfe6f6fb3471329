"""What one agent knows of itself: :class:`AgentStatus`, for logs, summaries and peers.

Positions world ENU (m), yaw in degrees ENU, latencies in ms, speeds in m/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fp_flight.vehicle import Phase

__all__ = ["AgentStatus"]


@dataclass
class AgentStatus:
    """What the agent knows of itself, for logs, summaries and peers."""

    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_deg: float = 0.0
    phase: str = Phase.CONNECTING.value
    n_frontiers: int = 0
    n_viewpoints: int = 0
    target: np.ndarray | None = None
    exploring_done: bool = False
    scans: int = 0
    odometry_failures: int = 0
    scans_skipped: int = 0  # real flights: older scans left when the odometry fell behind
    separation_held: int = 0  # control ticks a separation push was dropped near obstacles
    plans: int = 0
    plan_latency_ms: list[float] = field(default_factory=list)
    fp_latency_ms: list[float] = field(default_factory=list)
    registration_ms: list[float] = field(default_factory=list)  # wall ms of each register
    icp_ms: list[float] = field(default_factory=list)  # of which in KISS-ICP's calls
    icp_cpu_ms: list[float] = field(default_factory=list)  # their thread CPU time
    scan_age_ms: list[float] = field(default_factory=list)  # sweep start -> its pose, ms
    max_speed_cmd: float = 0.0
    max_accel_cmd: float = 0.0
    path_length: float = 0.0
    watchdog: str = "ok"  # the scan watchdog's state (fp_flight.scan_watchdog)
    worker_error: str | None = None  # why the perception/planning thread stopped, if it did
