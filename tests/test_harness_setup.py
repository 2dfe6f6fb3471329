"""The one mission -> emulator setup: the sensor the agent's model assumes is the sensor
that flies (a 180 deg LiDAR, a depth camera), in lockstep runs."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from emulator.autopilot.fleet import Fleet
from emulator.autopilot.vehicle import Vehicle
from emulator.clock import SimClock
from emulator.harness.lockstep import Lockstep
from emulator.harness.setup import sensor_config, setup_mission
from emulator.lidar_service import LidarService
from emulator.sensors import DepthCamera, DepthConfig, pose_matrix
from fp_flight.mission import MissionError, mission_from_dict
from fp_flight.perception.scan import Scan
from fp_flight.perception.scan_source import UdpScanSource


def _recorded_scans(mission_data: dict, out: Path, seconds: float) -> list[Scan]:
    """Step a lockstep run of ``mission_data`` for ``seconds`` sim s; every scan its agent
    received (sensor frame)."""
    ls = Lockstep(mission_from_dict(mission_data), out)
    got: list[Scan] = []
    for d in ls.drones:
        push = d.scans.push
        d.scans.push = lambda scan, push=push: (got.append(scan), push(scan))[1]
    try:
        while ls.clock.now_ns() < seconds * 1e9 and ls.step() is None:
            pass
    finally:
        ls.close()
    return got


def test_lockstep_lidar_has_the_missions_horizontal_fov(tmp_path: Path) -> None:
    scans = _recorded_scans({
        "world": {"size": [12.0, 12.0]},
        "team": {"starts": [{"x": 1.0, "y": 1.0, "z": 1.0}]},  # above the ground it sees
        "sensor": {"points": 2000, "fov_h": 180.0},
        "success": {"time_limit": 5.0},
    }, tmp_path, seconds=2.0)
    assert len(scans) >= 15
    pts = np.concatenate([s.points for s in scans])
    az = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
    assert len(pts) > 10_000
    # the agent's gain model assumes +-90 deg about the sensor's x axis
    assert az.max() - az.min() <= 180.0 + 1e-3, (az.min(), az.max())
    assert np.abs(az).max() <= 90.0 + 1e-3
    assert az.max() - az.min() > 170.0  # and the sweep fills it


DEPTH = {"model": "depth", "fov_h": 80.0, "fov_v_min": -20.0, "fov_v_max": 30.0,
         "width": 64, "height": 48, "range": 8.0}
"""A depth camera 80 x 50 deg, optical axis 5 deg above the sensor frame's x axis."""


def _assert_in_frustum(points: np.ndarray, sensor: dict) -> None:
    """Sensor-frame points inside the pinhole frustum the mission's sensor table names."""
    lo, hi = sensor["fov_v_min"], sensor["fov_v_max"]
    cam = points @ pose_matrix(pitch=-np.radians((lo + hi) / 2))[:3, :3]  # sensor -> camera
    x, y, z = cam.T.astype(np.float64)
    eps = 1e-4
    assert x.min() >= 0.3 - eps and x.max() <= sensor["range"] + eps  # depth = optical axis
    tan_h, tan_v = np.tan(np.radians(sensor["fov_h"] / 2)), np.tan(np.radians((hi - lo) / 2))
    assert np.all(np.abs(y) <= x * tan_h + eps) and np.all(np.abs(z) <= x * tan_v + eps)
    assert np.abs(y / x).max() > 0.95 * tan_h  # and the image spans it (the ground, sideways)


def test_lockstep_depth_camera_scans_lie_in_its_frustum(tmp_path: Path) -> None:
    scans = _recorded_scans({
        "world": {"size": [12.0, 12.0]},
        "team": {"starts": [{"x": 1.0, "y": 1.0, "z": 1.0, "yaw": 45.0}]},
        "sensor": DEPTH, "map": {"odometry": "autopilot"},
        "success": {"time_limit": 5.0},
    }, tmp_path, seconds=2.0)
    assert len(scans) >= 15
    assert all(len(s) <= 64 * 48 and np.all(s.times == 0.0) for s in scans)
    pts = np.concatenate([s.points for s in scans])
    assert len(pts) > 1000
    _assert_in_frustum(pts, DEPTH)


def test_lidar_service_casts_the_missions_depth_camera() -> None:
    mission = mission_from_dict({"world": {"size": [12.0, 12.0]},
                                 "team": {"starts": [{"x": 1.0, "y": 1.0, "z": 1.0}]},
                                 "sensor": DEPTH})
    source = UdpScanSource(("127.0.0.1", 0))
    setup = setup_mission(mission, source.port).emulator
    clock = SimClock()
    vehicles = [Vehicle(c, clock) for c in setup.vehicle_configs("px4")]
    service = LidarService(setup, vehicles, clock)
    service.attach(Fleet(vehicles, clock))
    assert isinstance(service.sensors[0], DepthCamera)
    try:
        for _ in range(25):  # 0.5 s at 50 Hz: 5 frames at 10 Hz
            clock.advance(20_000_000)
            service(vehicles, clock.now_ns())
        deadline = time.monotonic() + 5.0
        scans = []
        while len(scans) < 5 and time.monotonic() < deadline:
            scans += source.poll()
            time.sleep(0.02)
    finally:
        service.close()
        source.close()
    assert len(scans) == 5 and service.errors == 0
    _assert_in_frustum(np.concatenate([s.points for s in scans]), DEPTH)


def test_a_depth_camera_needs_a_pinhole_field_of_view() -> None:
    with pytest.raises(MissionError, match="fov_h"):  # fov_h defaults to 360
        mission_from_dict({"sensor": {"model": "depth"}})
    assert isinstance(sensor_config(mission_from_dict({"sensor": DEPTH})), DepthConfig)
