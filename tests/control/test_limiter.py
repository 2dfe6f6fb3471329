"""The setpoint limiter: no output ever breaks a limit, whatever comes in."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fp_flight.control.limiter import Geofence, LimitedSetpoint, SetpointLimiter
from fp_flight.control.setpoint import Setpoint, wrap_deg
from fp_flight.mission import LimitsConfig

LIMITS = LimitsConfig(v_max=1.0, a_max=1.0, vz_max=0.5, yaw_rate_max=45.0)
FENCE = Geofence.from_bounds(np.zeros(3), np.array([20.0, 20.0, 3.0]), 1.0)
TOL = 1e-6

anything = st.floats(allow_nan=True, allow_infinity=True, width=64)
near = st.floats(-30.0, 30.0)
coord = st.one_of(near, near, near, anything)
vel = st.one_of(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0), anything)
step_ns = st.one_of(st.integers(50_000_000, 50_000_000), st.integers(-100_000_000, 2_000_000_000))
setpoint_input = st.tuples(step_ns, st.tuples(coord, coord, coord), st.tuples(vel, vel, vel),
                           st.one_of(st.floats(-720, 720), anything))


def check_pair(q: LimitedSetpoint, o: LimitedSetpoint) -> None:
    dt = (o.t_ns - q.t_ns) / 1e9
    assert dt >= 0
    v, p = o.velocity, o.position
    assert np.all(np.isfinite(p)) and np.all(np.isfinite(v)) and math.isfinite(o.yaw_deg)
    assert np.linalg.norm(v) <= LIMITS.v_max + TOL
    assert abs(v[2]) <= LIMITS.vz_max + TOL
    assert np.linalg.norm(v - q.velocity) <= LIMITS.a_max * dt * (1 + TOL) + TOL
    assert np.linalg.norm(p - q.position) <= LIMITS.v_max * dt * (1 + TOL) + TOL
    assert abs(p[2] - q.position[2]) <= LIMITS.vz_max * dt * (1 + TOL) + TOL
    assert abs(wrap_deg(o.yaw_deg - q.yaw_deg)) <= LIMITS.yaw_rate_max * dt + TOL
    assert FENCE.contains(p, tol=TOL)
    # towards every face the drone can still brake before it
    a = LIMITS.a_max
    assert np.all(v <= np.sqrt(2 * a * np.maximum(FENCE.hi - p, 0)) + TOL)
    assert np.all(-v <= np.sqrt(2 * a * np.maximum(p - FENCE.lo, 0)) + TOL)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(setpoint_input, min_size=1, max_size=60))
def test_no_output_breaks_a_limit(inputs):
    lim = SetpointLimiter(LIMITS, FENCE)
    lim.reset(np.array([5.0, 5.0, 1.0]), 0.0, 0)
    prev = None
    t = 0
    nans = 0
    for dt_ns, p, v, yaw in inputs:
        t += dt_ns
        bad = not all(math.isfinite(x) for x in (*p, *v, yaw))
        nans += bad
        out = lim.apply(Setpoint(t, p, v, yaw))
        assert isinstance(out, LimitedSetpoint)
        if bad:
            assert out.limited and ("nan" in out.reasons or "time" in out.reasons)
        if prev is not None:
            check_pair(prev, out)
        prev = out
    assert lim.counts["nan"] <= nans and lim.n_in == len(inputs)


def test_feasible_inputs_pass_unchanged():
    lim = SetpointLimiter(LIMITS, FENCE)
    lim.reset(np.array([1.0, 1.0, 1.0]), 0.0, 0)
    v = np.zeros(3)
    p = np.array([1.0, 1.0, 1.0])
    for k in range(1, 100):  # accelerate along x at 0.8 m/s^2 up to 0.8 m/s
        v = np.array([min(0.8, 0.8 * k * 0.05), 0.0, 0.0])
        p = p + v * 0.05
        out = lim.apply(Setpoint(k * 50_000_000, p, v, 0.0))
        assert not out.limited, out.reasons
        assert np.allclose(out.position, p) and np.allclose(out.velocity, v)


def test_speed_and_acceleration_are_clamped():
    lim = SetpointLimiter(LIMITS, FENCE)
    lim.reset(np.array([5.0, 5.0, 1.0]), 0.0, 0)
    out = lim.apply(Setpoint(50_000_000, [5.0, 5.0, 1.0], [10.0, 0.0, 0.0], 0.0))
    assert out.limited and "speed" in out.reasons and "accel" in out.reasons
    assert np.isclose(np.linalg.norm(out.velocity), 0.05)  # a_max * dt
    for k in range(2, 60):
        out = lim.apply(Setpoint(k * 50_000_000, [5.0, 5.0, 1.0], [10.0, 0.0, 0.0], 0.0))
    assert np.isclose(np.linalg.norm(out.velocity), 1.0)  # reached v_max, not beyond


def test_position_jump_is_stepped():
    lim = SetpointLimiter(LIMITS, FENCE)
    lim.reset(np.array([5.0, 5.0, 1.0]), 0.0, 0)
    out = lim.apply(Setpoint(100_000_000, [15.0, 5.0, 1.0], [0.0, 0.0, 0.0], 0.0))
    assert "step" in out.reasons
    assert np.isclose(out.position[0], 5.1)


def test_nan_holds_and_is_counted():
    lim = SetpointLimiter(LIMITS, FENCE)
    lim.reset(np.array([5.0, 5.0, 1.0]), 30.0, 0)
    out = lim.apply(Setpoint(50_000_000, [math.nan, 5.0, 1.0], [0.0, 0.0, 0.0], 0.0))
    assert out.reasons == ("nan",) and lim.counts["nan"] == 1
    assert np.allclose(out.position, [5.0, 5.0, 1.0]) and np.allclose(out.velocity, 0)
    assert out.yaw_deg == 30.0


def test_no_anchor_and_garbage_first_is_a_clear_error():
    lim = SetpointLimiter(LIMITS, FENCE)
    with pytest.raises(RuntimeError, match="reset"):
        lim.apply(Setpoint(0, [math.nan] * 3, [0, 0, 0], 0.0))
    held = SetpointLimiter(LIMITS, FENCE, hold_position=np.array([2.0, 2.0, 1.0]))
    out = held.apply(Setpoint(0, [math.nan] * 3, [0, 0, 0], 0.0))
    assert np.allclose(out.position, [2.0, 2.0, 1.0])


def test_geofence_clamps_and_brakes_outward_velocity():
    lim = SetpointLimiter(LIMITS, FENCE)
    lim.reset(np.array([19.0, 5.0, 1.0]), 0.0, 0)
    outs = []
    for k in range(1, 200):  # push east, out of the fence (hi x = 21)
        outs.append(lim.apply(Setpoint(k * 50_000_000, [30.0, 5.0, 1.0], [1.0, 0.0, 0.0], 0.0)))
    assert "geofence" in outs[-1].reasons
    assert outs[-1].position[0] <= FENCE.hi[0] + 1e-9
    assert abs(outs[-1].velocity[0]) < 1e-3
    assert max(o.position[0] for o in outs) <= FENCE.hi[0] + 1e-9


def test_yaw_rate_wraps_the_short_way():
    lim = SetpointLimiter(LIMITS, FENCE)
    lim.reset(np.array([5.0, 5.0, 1.0]), 170.0, 0)
    out = lim.apply(Setpoint(100_000_000, [5.0, 5.0, 1.0], [0, 0, 0], -170.0))
    assert "yaw_rate" in out.reasons
    assert np.isclose(out.yaw_deg, 174.5)  # +4.5 deg towards -170 through 180


def test_time_going_backwards_repeats_the_last_output():
    lim = SetpointLimiter(LIMITS, FENCE)
    lim.reset(np.array([5.0, 5.0, 1.0]), 0.0, 1_000_000_000)
    out = lim.apply(Setpoint(500_000_000, [6.0, 5.0, 1.0], [0, 0, 0], 0.0))
    assert out.reasons == ("time",) and out.t_ns == 1_000_000_000
    assert np.allclose(out.position, [5.0, 5.0, 1.0])


def test_limited_setpoint_cannot_be_forged():
    with pytest.raises(TypeError):
        LimitedSetpoint(0, np.zeros(3), np.zeros(3), 0.0, False, (), object())
