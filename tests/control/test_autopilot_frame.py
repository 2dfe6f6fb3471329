"""Map-frame setpoints in the autopilot's frame: odometry drift must not come off the margin.

The crafted case: the odometry has drifted 0.5 m towards a trunk. The planner keeps the path
0.75 m (drone radius 0.25 + margin 0.5) from the trunk as mapped; flown as is in the
autopilot's frame (which is truth here, as in the emulator) the drone passes 0.25 m from the
real trunk: a strike. Converted by :class:`AutopilotFrame` it passes 0.75 m away.
"""

import numpy as np
import pytest

from fp_flight.clock import NS_PER_S
from fp_flight.control.autopilot_frame import AutopilotFrame
from fp_flight.control.limiter import Geofence, SetpointLimiter
from fp_flight.control.setpoint import Setpoint
from fp_flight.control.trajectory import Trajectory
from fp_flight.mission import LimitsConfig

NS = NS_PER_S
TICK = NS // 20
LIMITS = LimitsConfig()
TRUNK, TRUNK_R, DRONE_R = np.array([5.0, 0.0]), 0.3, 0.25
DRIFT = np.array([0.0, 0.5, 0.0])  # map minus truth: the odometry has slid towards +y


def fly(frame: AutopilotFrame | None, drift: np.ndarray = DRIFT) -> tuple[float, float]:
    """Fly a map-frame path past the trunk (the trunk mapped at truth + drift) with a
    point-mass drone tracking its autopilot-frame setpoints (velocity loop tau 0.25 s) and
    odometry = truth + drift seen at 10 Hz with 100 ms latency; it hovers 6 s at the start
    first (the drift accrued long before). Returns the smallest true clearance to the trunk
    surface (m) and the largest map-frame cross-track error (m) once under way."""
    mapped_trunk = TRUNK + drift[:2]
    y = mapped_trunk[1] - (TRUNK_R + DRONE_R + LIMITS.safety_margin)  # 0.75 m clear, mapped
    truth = np.array([0.0, y, 1.2]) - drift  # the drone is where the odometry says, + drift
    path = np.array([[0.0, y, 1.2], [10.0, y, 1.2]])
    traj = Trajectory.along(path, 0, LIMITS)
    limiter = SetpointLimiter(LIMITS, Geofence.from_bounds(np.full(3, -20.0),
                                                           np.full(3, 20.0), 1.0))
    limiter.reset(truth, 0.0, -6 * NS)
    vel = np.zeros(3)
    stamps: list[tuple[int, np.ndarray]] = []
    worst, err = np.inf, 0.0
    for t in range(-6 * NS, 14 * NS, TICK):
        if frame is not None:
            frame.record(t, truth)
        stamps.append((t, truth + drift))
        if t % (NS // 10) == 0 and t >= -5 * NS:  # a scan from 100 ms ago registers
            s_t, s_p = next((a, b) for a, b in reversed(stamps) if a <= t - NS // 10)
            if frame is not None:
                frame.observe(s_t, s_p)
        sp = traj.sample(t)
        if frame is not None:
            sp = frame.to_autopilot(sp)
        out = limiter.apply(sp)
        for _ in range(5):  # the autopilot: position P loop + velocity feed-forward, lag
            v_des = (out.position - truth) + out.velocity
            vel += (v_des - vel) / 0.25 * (TICK / NS / 5)
            truth = truth + vel * (TICK / NS / 5)
        worst = min(worst, float(np.hypot(*(truth[:2] - TRUNK))) - TRUNK_R)
        if t > 0:
            err = max(err, abs(float((truth + drift)[1]) - y))
    return worst, err


def test_drift_towards_a_trunk_is_a_strike_when_flown_in_the_map_frame():
    clearance, err = fly(None)
    assert clearance < DRONE_R + 0.05  # the crash the emulator saw
    assert err > 0.45  # the drone is the drift away from where its map says


def test_setpoints_converted_to_the_autopilot_frame_keep_the_margin():
    clearance, err = fly(AutopilotFrame())
    assert clearance > DRONE_R + LIMITS.safety_margin - 0.1
    assert err < 0.15


def test_no_drift_no_change():
    clearance, err = fly(AutopilotFrame(), drift=np.zeros(3))
    assert clearance > 0.7 and err < 0.1
    frame = AutopilotFrame()
    for t in range(0, 2 * NS, TICK):
        frame.record(t, np.array([t / NS, 0.0, 1.0]))  # moving at 1 m/s
    # the odometry is exact but late: the stamp, not the arrival time, is what counts
    assert frame.observe(NS, np.array([1.0, 0.0, 1.0]))
    assert np.allclose(frame.target, 0.0, atol=1e-9)
    sp = frame.to_autopilot(Setpoint(2 * NS, [3.0, 4.0, 1.0], [1.0, 0.0, 0.0], 10.0))
    assert np.allclose(sp.position, [3.0, 4.0, 1.0]) and sp.yaw_deg == 10.0


def test_height_is_left_to_the_autopilot_unless_vertical():
    for vertical, want in ((False, [0.3, 0.0, 0.0]), (True, [0.3, 0.0, -0.4])):
        frame = AutopilotFrame(vertical=vertical)
        for t in range(0, NS, TICK):
            frame.record(t, np.array([1.3, 0.0, 1.0]))
        assert frame.observe(NS // 2, np.array([1.0, 0.0, 1.4]))  # odometry 0.4 m high
        assert np.allclose(frame.target, want)


def test_offset_slews_at_the_rate_limit_and_never_jumps():
    frame = AutopilotFrame(max_rate=0.1)
    assert np.allclose(frame.offset(0), 0.0)
    for t in range(0, NS, TICK):
        frame.record(t, np.array([1.0, 2.0, 1.0]))
    assert frame.observe(NS // 2, np.array([1.0, 1.0, 1.0]))  # the map is 1 m off in y
    assert np.allclose(frame.target, [0.0, 1.0, 0.0])
    prev = frame.offset(0)
    for t in range(TICK, 20 * NS, TICK):
        cur = frame.offset(t)
        assert np.linalg.norm(cur - prev) <= 0.1 * TICK / NS + 1e-12
        prev = cur
    assert np.allclose(prev, [0.0, 1.0, 0.0])  # reached after 10 s
    assert np.allclose(frame.offset(5 * NS), prev)  # time going back: no change


@pytest.mark.parametrize("stamp, pos", [
    (-1, [0.0, 0.0, 1.0]),  # older than the history
    (10 * NS, [0.0, 0.0, 1.0]),  # newer than the history
    (NS // 2, [np.nan, 0.0, 1.0]),  # a broken pose
    (NS // 2, [100.0, 0.0, 1.0]),  # a glitch far beyond max_offset
])
def test_bad_observations_change_nothing(stamp, pos):
    frame = AutopilotFrame()
    for t in range(0, NS, TICK):
        frame.record(t, np.array([0.0, 0.0, 1.0]))
    frame.record(NS // 4, np.array([9.0, 9.0, 9.0]))  # out of order: ignored
    frame.record(NS, np.array([np.inf, 0.0, 1.0]))  # non-finite: ignored
    assert not frame.observe(stamp, np.array(pos))
    assert np.allclose(frame.target, 0.0)
    assert frame.observe(NS // 2, np.array([0.0, -0.2, 1.0]))
    assert np.allclose(frame.target, [0.0, 0.2, 0.0])


def test_empty_history_observes_nothing():
    frame = AutopilotFrame()
    assert not frame.observe(0, np.zeros(3))
    assert np.allclose(frame.to_autopilot(Setpoint(0, [1, 2, 3], [0, 0, 0], 0.0)).position,
                       [1, 2, 3])
