"""The emulated depth camera: frame, FoV, range, depth against known geometry."""

from __future__ import annotations

import numpy as np
import pytest

from emulator.sensors import DepthCamera, DepthConfig, pose_matrix
from emulator.world import World, make_hall
from emulator.world.geometry import MeshParts, boxes


@pytest.fixture(scope="module")
def wall() -> World:
    """A wall whose face is the plane x = 5 (y, z within +-20 m)."""
    return World(boxes([[5, -20, -20]], [[6, 20, 20]]), MeshParts.empty(), ((0, -5, 0), (5, 5, 3)))


def test_depth_of_a_wall_and_the_field_of_view(wall: World) -> None:
    cam = DepthCamera(DepthConfig(width=64, height=48, noise=0.0), wall.scene)
    pts, times = cam.scan(pose_matrix(0.0, 0.0, 1.0))
    assert pts.shape == (64 * 48, 3) and pts.dtype == np.float32
    np.testing.assert_allclose(pts[:, 0], 5.0, atol=1e-4)  # x forward = depth
    half_h = np.degrees(np.arctan2(np.abs(pts[:, 1]), pts[:, 0])).max()
    half_v = np.degrees(np.arctan2(np.abs(pts[:, 2]), pts[:, 0])).max()
    assert 38.0 < half_h <= 40.0 and 28.0 < half_v <= 30.0
    assert pts[0, 1] > 0 and pts[0, 2] > 0  # first pixel: top left = +y (left), +z (up)
    assert np.all(times == 0.0)


def test_range_limit_rotation_and_no_nan(wall: World) -> None:
    cam = DepthCamera(DepthConfig(width=32, height=24, noise=0.0, range=4.0), wall.scene)
    assert len(cam.scan(pose_matrix(0.0, 0.0, 1.0))[0]) == 0  # wall beyond range
    pts, _ = DepthCamera(DepthConfig(noise=0.0), wall.scene).scan(
        pose_matrix(0.0, 0.0, 1.0, yaw=np.pi)
    )
    assert len(pts) == 0  # looking away from the wall
    noisy, _ = DepthCamera(DepthConfig(noise=0.05, dropout=0.3), make_hall().scene).scan(
        pose_matrix(9.0, 18.0, 1.5)
    )
    assert np.all(np.isfinite(noisy))
    assert 0.6 < len(noisy) / (160 * 120) < 0.8
