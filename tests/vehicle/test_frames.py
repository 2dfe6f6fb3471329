"""ENU <-> NED conversions with home offsets (round trips and known values)."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fp_flight.vehicle.frames import (
    LocalFrame,
    enu_to_ned_vector,
    enu_yaw_to_ned_rad,
    ned_to_enu_vector,
    ned_yaw_rad_to_enu_deg,
)

coord = st.floats(-1e4, 1e4, allow_nan=False)


def test_known_axes():
    assert np.allclose(enu_to_ned_vector([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0])  # east
    assert np.allclose(enu_to_ned_vector([0.0, 1.0, 0.0]), [1.0, 0.0, 0.0])  # north
    assert np.allclose(enu_to_ned_vector([0.0, 0.0, 1.0]), [0.0, 0.0, -1.0])  # up
    frame = LocalFrame((10.0, 20.0, 0.5))
    assert np.allclose(frame.to_ned([10.0, 20.0, 2.5]), [0.0, 0.0, -2.0])
    assert np.allclose(frame.to_ned([13.0, 24.0, 0.5]), [4.0, 3.0, 0.0])
    assert np.allclose(frame.to_enu([4.0, 3.0, -1.0]), [13.0, 24.0, 1.5])


def test_known_yaws():
    assert np.isclose(enu_yaw_to_ned_rad(90.0), 0.0)  # facing north
    assert np.isclose(enu_yaw_to_ned_rad(0.0), np.pi / 2)  # facing east
    assert np.isclose(ned_yaw_rad_to_enu_deg(np.pi), -90.0)  # south
    assert np.isclose(ned_yaw_rad_to_enu_deg(-np.pi / 2), -180.0)  # west


@given(coord, coord, coord, coord, coord, coord)
def test_position_round_trip(x, y, z, hx, hy, hz):
    frame = LocalFrame((hx, hy, hz))
    p = np.array([x, y, z])
    assert np.allclose(frame.to_enu(frame.to_ned(p)), p, atol=1e-6)
    assert np.allclose(ned_to_enu_vector(enu_to_ned_vector(p)), p)


@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_yaw_round_trip(yaw):
    back = ned_yaw_rad_to_enu_deg(enu_yaw_to_ned_rad(yaw))
    diff = (back - yaw + 180.0) % 360.0 - 180.0
    assert abs(diff) < 1e-6
    assert -180.0 <= back < 180.0


def test_batches():
    pts = np.arange(12.0).reshape(4, 3)
    frame = LocalFrame((1.0, 2.0, 3.0))
    assert frame.to_ned(pts).shape == (4, 3)
    assert np.allclose(frame.to_enu(frame.to_ned(pts)), pts)
