"""The one mission -> emulator setup: the sensor the agent's model assumes is the sensor
that flies (a 180 deg LiDAR, a depth camera), in lockstep runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from emulator.harness.lockstep import Lockstep
from fp_flight.mission import mission_from_dict
from fp_flight.perception.scan import Scan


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
