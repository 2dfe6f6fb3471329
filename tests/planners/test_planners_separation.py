"""separation_velocity keeps drones apart in a simple kinematic simulation."""

import numpy as np
import pytest

from fp_flight.planners import separation_velocity

V_MAX, DT, MIN_SEP = 1.0, 0.05, 1.5


def fly(starts: np.ndarray, goals: np.ndarray, seconds: float = 60.0,
        correct: bool = True) -> tuple[float, np.ndarray]:
    """Velocity-commanded drones flying straight at their goals at V_MAX; the correction is
    added before the speed limit. Returns (closest gap seen, final positions)."""
    pos = starts.astype(float).copy()
    vel = np.zeros_like(pos)
    closest = np.inf
    for _ in range(int(seconds / DT)):
        to_goal = goals - pos
        dist = np.linalg.norm(to_goal, axis=1, keepdims=True)
        nominal = to_goal / np.maximum(dist, 1e-9) * np.minimum(V_MAX, dist)
        cmd = nominal.copy()
        if correct:
            for i in range(len(pos)):
                cmd[i] += separation_velocity(pos[i], nominal[i], np.delete(pos, i, 0), MIN_SEP)
        speed = np.linalg.norm(cmd, axis=1, keepdims=True)
        vel = cmd * np.minimum(1.0, V_MAX / np.maximum(speed, 1e-9))
        pos += vel * DT
        gaps = np.linalg.norm(pos[:, None] - pos[None], axis=2)
        closest = min(closest, float(gaps[np.triu_indices(len(pos), 1)].min()))
    return closest, pos


@pytest.mark.parametrize("offset", [0.0, 0.3, -1.0])
def test_head_on_pair_keeps_separation_and_passes(offset):
    starts = np.array([[-10.0, 0, 1.2], [10.0, offset, 1.2]])
    goals = np.array([[10.0, 0, 1.2], [-10.0, offset, 1.2]])
    assert fly(starts, goals, correct=False)[0] < MIN_SEP  # without it: too close
    closest, final = fly(starts, goals)
    assert closest >= MIN_SEP
    np.testing.assert_allclose(final, goals, atol=0.5)  # they got past each other


def test_three_drones_crossing_keep_separation():
    ang = np.deg2rad([0, 120, 240])
    starts = np.c_[8 * np.cos(ang), 8 * np.sin(ang), np.full(3, 1.2)]
    goals = starts * [-1, -1, 1]
    closest, _ = fly(starts, goals, seconds=40)
    assert closest >= MIN_SEP


def test_correction_is_bounded_smooth_and_local():
    own, v = np.array([0.0, 0, 1.2]), np.array([1.0, 0, 0])
    assert not separation_velocity(own, v, np.array([[3.1, 0, 1.2]]), MIN_SEP).any()
    assert not separation_velocity(own, v, np.zeros((0, 3)), MIN_SEP).any()
    assert not separation_velocity(own, v, np.array([[np.nan, 0, 1.2]]), MIN_SEP).any()
    xs = np.linspace(0.01, 3.5, 400)
    out = np.array([separation_velocity(own, v, np.array([[x, 0, 1.2]]), MIN_SEP) for x in xs])
    assert np.isfinite(out).all() and (np.linalg.norm(out, axis=1) <= 2.0 + 1e-9).all()
    assert np.abs(np.diff(out, axis=0)).max() < 0.1  # no jumps over 9 mm steps
    assert (out[xs < 1.5, 0] < 0).all()  # pushes away from a peer ahead
    coincident = separation_velocity(own, v, own[None], MIN_SEP)
    assert np.linalg.norm(coincident) > 0
