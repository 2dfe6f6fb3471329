"""What a mission run achieved (``<name>.summary.json``) and its ground-truth log.

Both harnesses (lockstep and real time) write the same :class:`MissionSummary` and log
the truth the same way (:func:`log_truth`): each vehicle's true pose on
``/truth/uav{i}/pose`` (world ENU m, yaw quaternion) and the team's and each drone's
coverage (0..1) on ``/truth/coverage``, at mission time ``now_ns``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from emulator.autopilot.vehicle import Vehicle
from fp_flight.logging import LogWriter, topics, yaw_quat

ERROR_EVENTS = ("crash", "failsafe", "error", "battery")
"""Autopilot event kinds logged at level ``error`` (the rest at ``info``)."""


@dataclass
class MissionSummary:
    """What a run achieved; written as ``<name>.summary.json``. Times in simulated s
    (except ``wall_time_s``), coverage 0..1, lengths m, speeds m/s, accelerations m/s^2."""

    mission: str
    seed: int
    success: bool
    reason: str
    sim_time_s: float
    wall_time_s: float
    speed_x: float
    coverage: float
    time_to_target_s: float | None
    coverage_curve: list[tuple[float, float]] = field(default_factory=list)
    path_length_m: list[float] = field(default_factory=list)
    max_speed_cmd: float = 0.0
    max_accel_cmd: float = 0.0
    collisions: int = 0
    fp_latency_ms_median: float | None = None
    fp_latency_ms_p95: float | None = None
    log: str = ""

    def write(self, out_dir: Path) -> Path:
        """Write ``out_dir/<mission>.summary.json``; its path."""
        path = out_dir / f"{self.mission}.summary.json"
        path.write_text(json.dumps(asdict(self), indent=2))
        return path


def latency_stats(latencies_ms: list[float]) -> dict[str, float | None]:
    """``fp_latency_ms_median`` and ``fp_latency_ms_p95`` of FP step latencies (ms)."""
    return {"fp_latency_ms_median": float(np.median(latencies_ms)) if latencies_ms else None,
            "fp_latency_ms_p95": float(np.percentile(latencies_ms, 95)) if latencies_ms
            else None}


def log_truth(log: LogWriter, now_ns: int, vehicles: Mapping[int, Vehicle], team: float,
              per_drone: list[float], events: bool = False) -> None:
    """Log the true poses of ``vehicles`` (drone id -> vehicle) and the coverage (module
    doc); ``events``: first pop each vehicle's autopilot events into the log as text (only
    where the vehicles are stepped on this thread)."""
    for i, v in vehicles.items():
        if events:
            for ev in v.pop_events():
                level = "error" if ev.kind in ERROR_EVENTS else "info"
                log.text(ev.t_ns, level, f"autopilot{ev.system_id}", ev.text, drone=i)
        t = v.truth
        log.pose(topics.truth_pose(i), now_ns, t.position_enu, yaw_quat(np.radians(t.yaw_deg)))
    log.message(topics.TRUTH_COVERAGE, now_ns, {"team": team, "per_drone": per_drone})


def print_summary(s: MissionSummary) -> None:
    """One screen for a human at the end of a run."""
    tt = f"{s.time_to_target_s:.1f} s" if s.time_to_target_s is not None else "not reached"
    lat = (f"{s.fp_latency_ms_median:.1f} / {s.fp_latency_ms_p95:.1f} ms"
           if s.fp_latency_ms_median is not None else "n/a")
    lines = [
        f"mission   {s.mission} (seed {s.seed})",
        f"result    {'SUCCESS' if s.success else 'FAILED'}: {s.reason}",
        f"coverage  {s.coverage * 100:.1f} %   time to target: {tt}",
        f"time      {s.sim_time_s:.1f} sim s in {s.wall_time_s:.1f} wall s ({s.speed_x:.1f}x)",
        f"path      {', '.join(f'{p:.1f} m' for p in s.path_length_m)}",
        f"limits    max commanded speed {s.max_speed_cmd:.2f} m/s, collisions {s.collisions}",
        f"FP        latency median / p95 {lat}",
        f"log       {s.log}",
    ]
    print("\n".join(lines))


__all__ = ["MissionSummary", "latency_stats", "log_truth", "print_summary"]
