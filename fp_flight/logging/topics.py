"""The topic catalogue: every topic an fp-flight MCAP log carries, its schema and content.

Topics are per drone (``/uav{i}/...``, ``i`` = 0-based team index); emulator ground truth
lives under ``/truth/...`` and is absent in real flights. Log time of every message is ns
since the mission start (the clock object's ``now_ns()``). Positions are world ENU metres,
z up, unless the message's ``frame_id`` says otherwise; yaw in radians ENU (from +x, CCW);
quaternions are ``(x, y, z, w)``.

=============================  =========================  ====================================
topic                          schema                     content
=============================  =========================  ====================================
/mission                       fp_flight.Mission          once at start: name, team_size,
                                                          flavor, v_max, a_max, vz_max,
                                                          min_separation, bounds_min/max,
                                                          planner, fp, coverage_target,
                                                          time_limit
/tf                            foxglove.FrameTransform    world -> uav{i} (estimate), and
                                                          uav{i} -> uav{i}/lidar once
/uav{i}/pose                   foxglove.PoseInFrame       estimated world pose, frame "world"
/truth/uav{i}/pose             foxglove.PoseInFrame       emulator ground-truth pose
/uav{i}/scan                   foxglove.PointCloud        scan in frame "uav{i}/lidar", packed
                                                          float32 fields x, y, z, t (t: s since
                                                          scan start); every
                                                          ``logging.scan_every``-th scan
/uav{i}/map                    foxglove.PointCloud        occupied voxel centres, frame "world",
                                                          float32 x, y, z; every
                                                          ``logging.map_period`` s
/uav{i}/map_grid               foxglove.VoxelGrid         the same map as a dense uint8 grid
                                                          (field "occupancy": 0 unknown, 1
                                                          free, 2 occupied), ~50x smaller
                                                          than /map once compressed
/uav{i}/map_stats              fp_flight.MapStats         voxel counts (known, free, occupied),
                                                          frontiers, coverage_estimate (0..1)
/uav{i}/frontiers              foxglove.SceneUpdate       frontier voxels (cubes or spheres)
/uav{i}/viewpoints             foxglove.SceneUpdate       viewpoints, entity "priority" coloured
                                                          by priority, entity "cluster" by
                                                          DP-GMM component
/uav{i}/target                 foxglove.SceneUpdate       the chosen target (sphere + arrow)
/uav{i}/path                   foxglove.SceneUpdate       the planned path (line strip)
/uav{i}/setpoint               fp_flight.Setpoint         commanded position, velocity (m/s),
                                                          acceleration, yaw, limited (bool:
                                                          clipped by v_max / a_max)
/uav{i}/state                  fp_flight.VehicleState     achieved position, velocity, yaw,
                                                          mode (e.g. OFFBOARD, GUIDED, LAND),
                                                          armed, landed, in_control
/uav{i}/fp                     fp_flight.FpStep           per FP step: n_viewpoints,
                                                          n_components, component (k_c),
                                                          means (K x 3), weights (K),
                                                          latency_ms, best (index), joint_best
                                                          (P(k_c, I | xi) of the best)
/uav{i}/fp/responsibility      fp_flight.FpResponsibility one soft-clustering frame: positions
                                                          (N x 3), responsibilities (N x K),
                                                          means, weights; at a low rate
/uav{i}/comms                  fp_flight.CommsLink        per link, cumulative counters since
                                                          start: peer, bytes_tx, bytes_rx,
                                                          packets_tx, packets_rx, dropped,
                                                          reason (of the last drop); ~1 Hz
/uav{i}/mavlink/tx, /rx        fp_flight.Mavlink          decoded MAVLink: msgid, name, fields
/uav{i}/events                 foxglove.Log               this drone's events
/log                           foxglove.Log               every log line of the run
/truth/coverage                fp_flight.Coverage         ground-truth coverage (0..1): team,
                                                          per_drone list
=============================  =========================  ====================================

Use the functions below to spell topic names, and :func:`schema_for` to look a schema up.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

MISSION = "/mission"
TF = "/tf"
LOG = "/log"
TRUTH_COVERAGE = "/truth/coverage"


@dataclass(frozen=True)
class TopicSpec:
    """One catalogue entry. ``pattern`` uses ``{i}`` for the drone index."""

    pattern: str
    schema: str
    description: str

    def regex(self) -> re.Pattern[str]:
        return re.compile("^" + re.escape(self.pattern).replace(r"\{i\}", r"(\d+)") + "$")


CATALOGUE: tuple[TopicSpec, ...] = (
    TopicSpec(MISSION, "fp_flight.Mission", "mission name, team size, limits, bounds"),
    TopicSpec(TF, "foxglove.FrameTransform", "world -> uav{i}, uav{i} -> uav{i}/lidar"),
    TopicSpec(LOG, "foxglove.Log", "every log line"),
    TopicSpec(TRUTH_COVERAGE, "fp_flight.Coverage", "ground-truth coverage, team and per drone"),
    TopicSpec("/truth/uav{i}/pose", "foxglove.PoseInFrame", "ground-truth world pose"),
    TopicSpec("/uav{i}/pose", "foxglove.PoseInFrame", "estimated world pose"),
    TopicSpec("/uav{i}/scan", "foxglove.PointCloud", "scan, frame uav{i}/lidar, x y z t"),
    TopicSpec("/uav{i}/map", "foxglove.PointCloud", "occupied voxel centres, world frame"),
    TopicSpec("/uav{i}/map_grid", "foxglove.VoxelGrid", "dense occupancy grid, world frame"),
    TopicSpec("/uav{i}/map_stats", "fp_flight.MapStats", "voxel counts, coverage estimate"),
    TopicSpec("/uav{i}/frontiers", "foxglove.SceneUpdate", "frontier voxels"),
    TopicSpec("/uav{i}/viewpoints", "foxglove.SceneUpdate", "viewpoints by priority/cluster"),
    TopicSpec("/uav{i}/target", "foxglove.SceneUpdate", "chosen target"),
    TopicSpec("/uav{i}/path", "foxglove.SceneUpdate", "planned path"),
    TopicSpec("/uav{i}/setpoint", "fp_flight.Setpoint", "commanded setpoint"),
    TopicSpec("/uav{i}/state", "fp_flight.VehicleState", "achieved state, mode"),
    TopicSpec("/uav{i}/fp", "fp_flight.FpStep", "FP internals per step"),
    TopicSpec("/uav{i}/fp/responsibility", "fp_flight.FpResponsibility", "soft clustering"),
    TopicSpec("/uav{i}/comms", "fp_flight.CommsLink", "per-link cumulative counters"),
    TopicSpec("/uav{i}/mavlink/tx", "fp_flight.Mavlink", "MAVLink sent, decoded"),
    TopicSpec("/uav{i}/mavlink/rx", "fp_flight.Mavlink", "MAVLink received, decoded"),
    TopicSpec("/uav{i}/events", "foxglove.Log", "this drone's events"),
)

_COMPILED = tuple((spec.regex(), spec) for spec in CATALOGUE)


def uav(i: int, leaf: str) -> str:
    """``uav(2, "pose") -> "/uav2/pose"``."""
    return f"/uav{int(i)}/{leaf}"


def truth_pose(i: int) -> str:
    """Ground-truth pose topic of drone ``i``."""
    return f"/truth/uav{int(i)}/pose"


def lidar_frame(i: int) -> str:
    """Frame id of drone ``i``'s LiDAR (scans are in it)."""
    return f"uav{int(i)}/lidar"


def body_frame(i: int) -> str:
    """Frame id of drone ``i``'s body (child of ``world`` on ``/tf``)."""
    return f"uav{int(i)}"


def match(topic: str) -> tuple[TopicSpec, int | None] | None:
    """The catalogue entry of ``topic`` and its drone index (None for team topics)."""
    for rx, spec in _COMPILED:
        m = rx.match(topic)
        if m:
            return spec, (int(m.group(1)) if m.groups() else None)
    return None


def schema_for(topic: str) -> str | None:
    """Schema name of a catalogue topic, or None for a topic not in the catalogue."""
    found = match(topic)
    return found[0].schema if found else None
