"""Trajectories along polylines: within limits at any sampling, reaching the goal."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fp_flight.control.limiter import Geofence, SetpointLimiter
from fp_flight.control.setpoint import wrap_deg
from fp_flight.control.trajectory import Trajectory, TrajectoryLimits
from fp_flight.mission import LimitsConfig

LIM = LimitsConfig()  # 1 m/s, 1 m/s^2, 0.5 m/s vertical, 45 deg/s


def dense(tr, dt_s=0.01):
    t = np.arange(tr.t0_ns - 10**8, tr.end_ns + 10**9, int(dt_s * 1e9))
    return t, *tr.sample_many(t)


def seg_distance(points, path):
    a, b = path[:-1], path[1:]
    ab = b - a
    d = np.full(len(points), np.inf)
    for ai, abi in zip(a, ab, strict=True):
        t = np.clip((points - ai) @ abi / max(abi @ abi, 1e-12), 0, 1)
        d = np.minimum(d, np.linalg.norm(points - (ai + t[:, None] * abi), axis=1))
    return d


def assert_within_limits(tr, dt_s=0.01):
    t, p, v = dense(tr, dt_s)
    assert np.linalg.norm(v, axis=1).max() <= LIM.v_max + 1e-9
    assert np.abs(v[:, 2]).max() <= LIM.vz_max + 1e-9
    acc = np.linalg.norm(np.diff(v, axis=0), axis=1) / dt_s
    assert acc.max() <= LIM.a_max * (1 + 1e-6)
    return t, p, v


def test_straight_line_timing_and_goal():
    tr = Trajectory.along([[0, 0, 1], [10, 0, 1]], 5_000_000_000, LIM)
    assert tr.duration_s == pytest.approx(11.0)  # 1 s up, 9 s cruise, 1 s down
    t, p, v = assert_within_limits(tr)
    assert np.allclose(tr.sample(tr.end_ns).position, [10, 0, 1])
    assert np.allclose(tr.sample(tr.end_ns).velocity, 0)
    assert np.allclose(tr.sample(0).position, [0, 0, 1])
    assert tr.sample(tr.t0_ns + 6_000_000_000).velocity[0] == pytest.approx(1.0)


def test_corners_are_blended_within_the_cut():
    path = np.array([[0, 0, 1], [4, 0, 1], [4, 4, 1.5], [0, 4, 1.5], [0.3, 4.2, 1.5], [2, 2, 1]])
    tr = Trajectory.along(path, 0, LIM, start_yaw_deg=0.0, end_yaw_deg=170.0)
    t, p, v = assert_within_limits(tr)
    assert seg_distance(p, path).max() <= TrajectoryLimits().corner_cut + 1e-6
    speeds = np.linalg.norm(v, axis=1)
    assert speeds.max() > 0.9  # it does cruise between corners
    assert np.allclose(p[-1], path[-1])
    end = tr.sample(tr.end_ns)
    assert end.yaw_deg == pytest.approx(170.0)


def test_vertical_segments_respect_vz():
    tr = Trajectory.along([[0, 0, 0.5], [0, 0, 2.5], [1, 0, 2.5]], 0, LIM)
    t, p, v = assert_within_limits(tr)
    assert np.abs(v[:, 2]).max() == pytest.approx(LIM.vz_max)


def test_yaw_rate_is_limited():
    tr = Trajectory.along([[0, 0, 1], [1, 0, 1]], 0, LIM, start_yaw_deg=-170, end_yaw_deg=100)
    ts = np.arange(0, tr.end_ns + 10**9, 10**7)
    yaws = np.array([tr.sample(int(t)).yaw_deg for t in ts])
    steps = np.abs(wrap_deg(np.diff(yaws)))
    assert steps.max() <= LIM.yaw_rate_max * 0.01 + 1e-9
    assert yaws[-1] == pytest.approx(100.0)
    assert tr.end_ns >= 90 / 45 * 1e9  # -170 -> 100 the short way is 90 deg


def test_single_point_and_duplicates():
    tr = Trajectory.along([[1, 2, 3], [1, 2, 3]], 0, LIM)
    assert tr.duration_s == 0.0
    assert np.allclose(tr.sample(10**9).position, [1, 2, 3])
    with pytest.raises(ValueError):
        Trajectory.along(np.zeros((0, 3)), 0, LIM)


def test_samples_pass_the_limiter_unchanged_at_20hz():
    path = np.array([[1, 1, 1], [6, 1, 1.5], [6, 7, 1.5], [2, 3, 1.0]])
    tr = Trajectory.along(path, 0, LIM, start_yaw_deg=0.0, end_yaw_deg=-120.0)
    lim = SetpointLimiter(LIM, Geofence.from_bounds(np.zeros(3), np.full(3, 10.0), 1.0))
    lim.reset(path[0], 0.0, 0)
    for t in range(50_000_000, tr.end_ns + 10**9, 50_000_000):
        out = lim.apply(tr.sample(t))
        assert not out.limited, (t, out.reasons)
    assert np.allclose(out.position, path[-1])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10), st.floats(0.5, 2.5)),
                min_size=2, max_size=8),
       st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)))
def test_random_paths_stay_within_limits(points, v0):
    path = np.array(points)
    tr = Trajectory.along(path, 0, LIM, start_velocity=np.array(v0))
    assert_within_limits(tr, dt_s=0.02)
    assert np.allclose(tr.sample(tr.end_ns).position, path[-1])


def test_replanning_in_flight_continues_without_stopping():
    lim = SetpointLimiter(LIM, Geofence.from_bounds(np.zeros(3), np.full(3, 20.0), 1.0))
    first = Trajectory.along([[1, 1, 1], [15, 1, 1]], 0, LIM)
    lim.reset([1, 1, 1], 0.0, 0)
    t = 0
    for t in range(50_000_000, 5_000_000_001, 50_000_000):
        out = lim.apply(first.sample(t))
    assert np.linalg.norm(out.velocity) == pytest.approx(1.0)
    # a new plan from the current setpoint, same direction, then a turn
    second = Trajectory.along([out.position, [10, 1, 1], [10, 6, 1]], t, LIM,
                              start_velocity=out.velocity)
    assert second.sample(t).velocity[0] == pytest.approx(1.0)
    speeds = []
    for t2 in range(t + 50_000_000, second.end_ns + 10**9, 50_000_000):
        out = lim.apply(second.sample(t2))
        assert not out.limited, out.reasons
        speeds.append(np.linalg.norm(out.velocity))
    assert min(speeds[:20]) > 0.9  # it did not stop and restart
    assert np.allclose(out.position, [10, 6, 1])
    # a start velocity against the path is not used (the limiter brakes it)
    back = Trajectory.along([[5, 1, 1], [1, 1, 1]], 0, LIM, start_velocity=[1.0, 0, 0])
    assert np.allclose(back.sample(0).velocity, 0)
    assert_within_limits(back)


def test_a_last_waypoint_within_a_micrometre_is_still_the_exact_goal():
    # found by hypothesis: the repeat check dropped the last waypoint instead of the first
    path = np.array([[0.0, 0.0, 1.0], [0.0, 1.1920929e-07, 1.0]])
    tr = Trajectory.along(path, 0, LIM)
    assert np.array_equal(tr.goal, path[-1])
    assert np.array_equal(tr.sample(tr.end_ns).position, path[-1])
