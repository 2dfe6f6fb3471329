"""fp_flight.pose_history.PoseHistory: one history of autopilot poses, two edge rules
(held past the newest sample for scan placement, bracketed for the frame comparison)."""

import numpy as np

from fp_flight.pose_history import PoseHistory

MS = 1_000_000


def _history(hold_ns: int) -> PoseHistory:
    h = PoseHistory(1.0, hold_ns=hold_ns)
    h.add(0, np.array([0.0, 0.0, 1.0]), 0.0)
    h.add(100 * MS, np.array([0.1, 0.0, 1.0]), 0.1)  # 1 m/s along x, 1 rad/s
    return h


def test_bracketed_history_answers_only_between_its_samples():
    h = _history(hold_ns=0)
    np.testing.assert_array_equal(h.position_at(100 * MS), [0.1, 0.0, 1.0])  # exact
    np.testing.assert_allclose(h.position_at(25 * MS), [0.025, 0.0, 1.0])
    assert h.position_at(-1) is None and h.position_at(100 * MS + 1) is None
    assert h.at(np.array([100 * MS + 1])) == "autopilot pose too old"
    assert h.at(np.array([-1])) == "scan older than the autopilot pose history"


def test_held_history_extrapolates_the_newest_velocity_up_to_hold_ns():
    h = _history(hold_ns=200 * MS)
    pos, yaw = h.at(np.array([150 * MS, 300 * MS]))
    np.testing.assert_allclose(pos[:, 0], [0.15, 0.3])
    np.testing.assert_allclose(yaw, [0.15, 0.3])
    np.testing.assert_allclose(h.position_at(150 * MS), pos[0])
    assert h.position_at(300 * MS + 1) is None
    assert h.at(np.array([300 * MS + 1])) == "autopilot pose too old"


def test_bad_and_late_samples_are_ignored_and_old_ones_dropped():
    h = PoseHistory(1.0)
    assert h.at(np.array([0])) == "no autopilot pose yet" and h.position_at(0) is None
    h.add(0, np.zeros(3))
    h.add(10 * MS, np.array([np.nan, 0.0, 0.0]))
    h.add(10 * MS, np.zeros(3), float("inf"))
    h.add(0, np.ones(3))  # not newer than the newest
    assert len(h) == 1
    h.add(1500 * MS, np.ones(3))  # the first is now older than the horizon
    assert len(h) == 1 and h.position_at(0) is None
