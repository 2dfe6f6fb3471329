"""Guards between plan and limiter: a braking run before a sharp turn at speed, and
separation pushes that never carry a setpoint into an obstacle."""

import numpy as np

from fp_flight.control.paths import DenseCrop, path_blocked
from fp_flight.control.safe_moves import braking_run_first, safe_separation, window
from fp_flight.control.setpoint import Setpoint
from fp_flight.perception import FREE, OCCUPIED
from fp_flight.planners import PeerInfo, targets_left_to_peers

V = 0.2
TIGHT = 0.25 + V


def _crop_with_trunk(center_xy, radius=0.15):
    """A 10 m x 10 m x 2.4 m free crop (origin 0) with one vertical trunk."""
    states = np.full((50, 50, 12), FREE, np.int8)
    c = (np.indices(states.shape[:2]).transpose(1, 2, 0) + 0.5) * V
    trunk = np.linalg.norm(c - np.asarray(center_xy), axis=2) <= radius + V / 2
    states[trunk, :] = OCCUPIED
    return DenseCrop(np.zeros(3), states, V)


def test_a_sharp_turn_at_speed_starts_with_the_braking_run():
    crop = _crop_with_trunk((8.0, 8.0))  # far away
    p = np.array([3.0, 3.0, 1.0])
    path = np.array([p, p + [0, 2.0, 0]])  # turn left, 90 deg
    out = braking_run_first(path, np.array([1.0, 0, 0]), 1.0, crop, TIGHT)
    assert out.shape == (3, 3)
    np.testing.assert_allclose(out[1], p + [0.5, 0, 0])  # v^2 / 2a straight on
    np.testing.assert_allclose(out[[0, 2]], path)
    same = braking_run_first(path, np.array([0.1, 0.95, 0]), 1.0, crop, TIGHT)
    assert same is path  # along the path already
    slow = braking_run_first(path, np.array([0.1, 0, 0]), 1.0, crop, TIGHT)
    assert slow is path


def test_a_braking_run_into_a_trunk_is_refused_and_a_blocked_way_on_goes_back():
    p = np.array([3.0, 3.0, 1.0])
    path = np.array([p, p + [0, 2.0, 0]])
    ahead = _crop_with_trunk((3.0 + 0.55, 3.0))  # the trunk 0.55 m straight on
    assert braking_run_first(path, np.array([1.0, 0, 0]), 1.0, ahead, TIGHT) is None
    # a trunk between the braking run's end and the path's next point: back to the start
    side = _crop_with_trunk((3.8, 3.8))
    out = braking_run_first(np.array([p, p + [0, 2.0, 0]]), np.array([1.0, 0, 0]), 1.0,
                            side, TIGHT)
    assert out.shape == (4, 3) and np.allclose(out[2], p)
    assert not path_blocked(side, out, TIGHT, ignore_radius=0.0)


def test_separation_push_never_enters_an_obstacle():
    crop = _crop_with_trunk((5.0, 5.8))  # trunk 0.8 m to the drone's left
    pos = np.array([5.0, 5.0, 1.0])
    sp = Setpoint(0, pos, np.array([1.0, 0, 0]), 0.0)
    toward = np.array([0.3, 0.8, 0.0])  # a peer on the right pushes left, into the trunk
    out = safe_separation(sp, toward, pos, crop, TIGHT, 1.0)
    np.testing.assert_allclose(out.velocity, [1.3, 0, 0])  # only the along-path part
    assert out.position[1] == pos[1]
    assert safe_separation(sp, np.array([0, 0.8, 0]), pos, crop, TIGHT, 1.0) is None
    away = safe_separation(sp, np.array([0, -0.8, 0]), pos, crop, TIGHT, 1.0)
    np.testing.assert_allclose(away.velocity, [1.0, -0.8, 0])
    assert safe_separation(sp, toward, pos, None, TIGHT, 1.0).velocity[1] == 0.8  # no map yet


def test_window_keeps_the_voxels_around_the_points():
    crop = _crop_with_trunk((5.0, 5.6))
    w = window(crop, np.array([[5.0, 5.0, 1.0], [5.2, 5.4, 1.0]]), TIGHT)
    assert w.states.shape[0] < 12 and w.states.shape[1] < 14
    ijk = np.floor((np.array([5.0, 5.6, 1.0]) - w.origin) / V).astype(int)
    assert w.states[tuple(ijk)] == OCCUPIED


def test_a_shared_target_is_left_to_the_drone_with_the_better_claim():
    target = np.array([5.0, 5.0, 1.0])
    a, b = np.array([2.0, 5.0, 1.0]), np.array([9.0, 5.0, 1.0])  # a is nearer
    # each sees the other's target: only the farther one leaves it
    assert len(targets_left_to_peers([PeerInfo(1, b, target=target)], a, 0)) == 0
    assert len(targets_left_to_peers([PeerInfo(0, a, target=target)], b, 1)) == 1
    # equally near: the lower id keeps it
    c = np.array([8.0, 5.0, 1.0])
    assert len(targets_left_to_peers([PeerInfo(1, c, target=target)], a, 0)) == 0
    assert len(targets_left_to_peers([PeerInfo(0, a, target=target)], c, 1)) == 1
    assert len(targets_left_to_peers([PeerInfo(2, b, target=target, alive=False)], c, 1)) == 0


def test_a_push_is_checked_along_the_drones_own_run_when_the_setpoint_ran_ahead():
    crop = _crop_with_trunk((5.0, 5.8))  # trunk 0.8 m to the drone's left
    pos = np.array([5.0, 5.0, 1.0])
    sp = Setpoint(0, np.array([6.5, 5.0, 1.0]), np.array([1.0, 0, 0]), 0.0)  # 1.5 m ahead
    dodge = np.array([-1.0, 0.8, 0.0])  # cancel the approach to a peer ahead, step left
    out = safe_separation(sp, dodge, pos, crop, TIGHT, 1.0)
    assert out is not None and out.velocity[1] == 0.0  # no sideways step into the trunk
    np.testing.assert_allclose(out.velocity, [0.0, 0.0, 0.0])  # it yields instead
