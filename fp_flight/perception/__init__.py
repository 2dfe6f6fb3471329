"""Onboard perception: scans -> KISS-ICP odometry -> sparse log-odds voxel map -> frontiers.

Frames: maps, frontiers and poses are world frame (ENU, metres); scans and odometry inputs
are sensor frame. See the module docstrings for units and semantics.
"""

from fp_flight.perception.filters import FilterCounts, FilteredScan, filter_scan
from fp_flight.perception.frontiers import Frontiers, FrontierTracker
from fp_flight.perception.map_delta import DeltaLayer, MapDelta
from fp_flight.perception.odometry import LidarOdometry, OdometryConfig, OdometryResult
from fp_flight.perception.scan import Scan
from fp_flight.perception.voxel_map import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    IntegrateStats,
    VoxelMap,
)

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "DeltaLayer",
    "FilterCounts",
    "FilteredScan",
    "FrontierTracker",
    "Frontiers",
    "IntegrateStats",
    "LidarOdometry",
    "MapDelta",
    "OdometryConfig",
    "OdometryResult",
    "Scan",
    "VoxelMap",
    "filter_scan",
]
