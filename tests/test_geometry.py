"""fp_flight.geometry: poses in radians, the sensor mount, sensor <-> body, yaw back."""

import math

import numpy as np
import pytest

from fp_flight.geometry import (
    body_pose_from_sensor,
    checked_pose,
    mount_transform,
    planar_pose,
    pose_matrix,
    sensor_pose_from_body,
    yaw_of,
)


def test_pose_matrix_turns_x_by_yaw_and_pitches_the_nose_down():
    T = pose_matrix(np.array([1.0, 2.0, 3.0]), math.pi / 2)
    np.testing.assert_allclose(T[:3, 0], [0.0, 1.0, 0.0], atol=1e-12)  # nose along +y
    np.testing.assert_allclose(T[:3, 3], [1.0, 2.0, 3.0])
    M = mount_transform(math.radians(30.0))
    np.testing.assert_allclose(M[:3, 0], [math.cos(math.radians(30.0)), 0.0,
                                          -math.sin(math.radians(30.0))], atol=1e-12)
    np.testing.assert_allclose(M[:3, 3], 0.0)


@pytest.mark.parametrize("yaw", [-3.0, -1.0, 0.0, 0.5, 2.5])
def test_yaw_of_inverts_pose_matrix_and_planar_pose(yaw):
    p = np.array([0.5, -1.0, 1.5])
    assert yaw_of(pose_matrix(p, yaw, math.radians(20.0))) == pytest.approx(yaw, abs=1e-12)
    np.testing.assert_allclose(planar_pose(p, math.cos(yaw), math.sin(yaw)), pose_matrix(p, yaw),
                               atol=1e-15)


def test_sensor_and_body_poses_round_trip_and_bad_poses_are_refused():
    body = pose_matrix(np.array([3.0, 4.0, 1.5]), 0.7)
    mount = mount_transform(math.radians(15.0))
    sensor = sensor_pose_from_body(body, mount)
    np.testing.assert_allclose(body_pose_from_sensor(sensor, mount), body, atol=1e-12)
    bad = body.copy()
    bad[0, 3] = np.nan
    with pytest.raises(ValueError):
        checked_pose(bad)
    with pytest.raises(ValueError):
        checked_pose(np.eye(3))
