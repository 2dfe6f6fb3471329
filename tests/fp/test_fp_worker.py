"""PrioritizerWorker: the control loop never waits; newest job wins; lockstep mode."""

import time

import numpy as np
import pytest

from fp_flight.fp import FrontierPrioritizer
from fp_flight.fp.worker import PrioritizerWorker


def scene(n, seed=0):
    rng = np.random.default_rng(seed)
    c = np.array([[5.0, 5, 1.5], [40, 8, 1.0], [25, 40, 2.0]])
    x = c[rng.integers(0, 3, n)] + rng.normal(0, [1.5, 1.5, 0.3], (n, 3))
    return x, rng.uniform(0, 10, n), c[0]


def test_submit_and_latest_never_block_on_a_slow_fit():
    x, g, r = scene(1200)
    with PrioritizerWorker(FrontierPrioritizer.paper()) as w:  # a cold N/2 fit: ~1 s
        t0 = time.perf_counter()
        w.submit(x, g, r, stamp_ns=1)
        t_submit = time.perf_counter() - t0
        deadline = time.monotonic() + 10
        while not w._busy and time.monotonic() < deadline:  # wait until the fit runs
            time.sleep(0.001)
        worst = 0.0
        for _ in range(20):
            t = time.perf_counter()
            assert w.latest() is None
            worst = max(worst, time.perf_counter() - t)
        t = time.perf_counter()
        w.submit(*scene(100, 1), stamp_ns=2)  # replaces nothing running, queues
        w.submit(*scene(100, 2), stamp_ns=3)  # replaces the queued one
        t_submit = max(t_submit, time.perf_counter() - t)
        # (bounds allow for GIL hand-offs on a busy 2-core machine; a fit takes ~1 s)
        assert t_submit < 0.1 and worst < 0.02
        assert w.wait_idle(timeout=60)
        pr = w.latest()
        assert pr is not None and pr.stamp_ns == 3 and len(pr.joint) == 100
        assert w.replaced == 1 and w.completed == 2 and w.submitted == 3 and w.errors == 0


def test_synchronous_mode_is_deterministic_and_matches_direct_calls():
    seq = [scene(200, s) for s in range(3)]
    direct = FrontierPrioritizer(seed=4)
    expected = [direct.prioritize(*s) for s in seq]
    for _ in range(2):
        w = PrioritizerWorker(FrontierPrioritizer(seed=4), synchronous=True)
        for i, s in enumerate(seq):
            w.submit(*s, stamp_ns=i * 10)
            pr = w.latest()
            assert pr.stamp_ns == i * 10
            np.testing.assert_array_equal(pr.joint, expected[i].joint)
        w.close()


def test_bad_input_is_rejected_at_submit_and_the_worker_keeps_serving():
    x, g, r = scene(50)
    with PrioritizerWorker(FrontierPrioritizer()) as w:
        bad = x.copy()
        bad[3, 1] = np.nan
        with pytest.raises(ValueError, match="positions"):
            w.submit(bad, g, r, stamp_ns=0)
        w.submit(x, g, r, stamp_ns=5)
        assert w.wait_idle(10) and w.latest().stamp_ns == 5


def test_a_failing_fit_is_counted_not_fatal():
    class Broken(FrontierPrioritizer):
        calls = 0

        def prioritize(self, positions, gains, robot_position):
            Broken.calls += 1
            if Broken.calls == 1:
                raise RuntimeError("boom")
            return super().prioritize(positions, gains, robot_position)

    x, g, r = scene(50)
    with PrioritizerWorker(Broken()) as w:
        w.submit(x, g, r, stamp_ns=1)
        assert w.wait_idle(10)
        assert w.errors == 1 and "boom" in w.last_error and w.latest() is None
        w.submit(x, g, r, stamp_ns=2)
        assert w.wait_idle(10) and w.latest().stamp_ns == 2


def test_close_stops_the_thread():
    w = PrioritizerWorker(FrontierPrioritizer())
    w.close()
    assert not w._thread.is_alive()
    with pytest.raises(RuntimeError, match="closed"):
        w.submit(*scene(10), stamp_ns=0)


def test_fits_run_with_pinned_thread_pools():
    from threadpoolctl import threadpool_info

    seen = []

    class Spy(FrontierPrioritizer):
        def prioritize(self, positions, gains, robot_position):
            seen.extend(p["num_threads"] for p in threadpool_info())
            return super().prioritize(positions, gains, robot_position)

    w = PrioritizerWorker(Spy(), synchronous=True, threads=1)
    w.submit(*scene(30), stamp_ns=0)
    assert seen and all(n == 1 for n in seen)
