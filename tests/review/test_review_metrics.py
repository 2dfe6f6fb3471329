"""Review metrics on hand-made tracks with known answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fp_flight.logging import LogWriter
from fp_flight.review import metrics
from fp_flight.review.load import load_flight


def test_crossings_of_an_x_and_parallel_lines() -> None:
    t = np.array([0.0, 10.0])
    a = np.array([[0.0, 0.0], [10.0, 10.0]])
    b = np.array([[0.0, 10.0], [10.0, 0.0]])
    (x, y, ta, tb), = metrics.crossings(t, a, t + 100, b)
    assert (x, y) == pytest.approx((5.0, 5.0)) and ta == pytest.approx(5.0)
    assert tb == pytest.approx(105.0)
    assert metrics.crossings(t, a, t, a + [0.0, 1.0]).shape == (0, 4)   # parallel
    # a zig-zag crossing a straight line 4 times, in blocks smaller than the polyline
    zz = np.column_stack([np.arange(9.0), np.where(np.arange(9) % 2, 1.0, -1.0)])
    line = np.array([[-1.0, 0.0], [3.5, 0.0], [9.0, 0.0]])
    hits = metrics.crossings(np.arange(9.0), zz, np.arange(3.0), line, block=3)
    assert len(hits) == 8 and np.allclose(hits[:, 1], 0)


def _track_log(path: Path, tracks: dict[int, np.ndarray], dt_s: float = 0.1) -> Path:
    with LogWriter(path) as log:
        for i, pts in tracks.items():
            for k, p in enumerate(pts):
                log.pose(f"/uav{i}/pose", int(k * dt_s * 1e9), p)
    return path


def test_overlap_is_counted_for_the_drone_that_crosses_later(tmp_path: Path) -> None:
    s = np.linspace(0, 1, 101)[:, None]
    first = np.hstack([10 * s, 10 * s, np.ones_like(s)])                 # t = 0..10 s
    later = np.vstack([np.tile([[10.0, 0.0, 1.0]], (150, 1)),            # waits 15 s
                       np.hstack([10 - 10 * s, 10 * s, np.ones_like(s)])])
    f = load_flight(_track_log(tmp_path / "x.mcap", {0: first, 1: later}))
    (o,) = metrics.overlaps(f)
    assert (o.drone, o.peer) == (1, 0)
    assert (o.x, o.y) == pytest.approx((5.0, 5.0), abs=0.3)
    assert o.t == pytest.approx(20.0, abs=0.2)
    s_ = metrics.summarise(f)
    assert s_["overlaps"] == 1 and [p["overlaps"] for p in s_["per_drone"]] == [0, 1]
    assert s_["per_drone"][0]["path_length_m"] == pytest.approx(10 * np.sqrt(2), rel=1e-3)


def test_separation_speed_and_time_to() -> None:
    t = np.arange(0, 10, 0.05)
    vel = np.column_stack([np.minimum(t, 2.0) * 0.5, np.zeros_like(t), np.zeros_like(t)])
    grid, speed, acc = metrics.speeds(t, vel)
    assert speed.max() == pytest.approx(1.0, abs=1e-6)
    assert np.median(acc[grid < 1.9]) == pytest.approx(0.5, abs=1e-6)
    assert acc[grid > 2.5].max() == pytest.approx(0.0, abs=1e-9)
    assert metrics.time_to(t, t / 10, 0.95) == pytest.approx(9.5)
    assert metrics.time_to(t, t / 100, 0.95) is None


def test_min_separation_between_two_drones(tmp_path: Path) -> None:
    n = 101
    x = np.linspace(0, 10, n)
    a = np.column_stack([x, np.zeros(n), np.ones(n)])
    b = np.column_stack([10 - x, np.full(n, 0.8), np.ones(n)])         # pass at 0.8 m
    f = load_flight(_track_log(tmp_path / "sep.mcap", {0: a, 1: b}))
    t, sep = metrics.separation(f, rate_hz=20)
    assert sep.min() == pytest.approx(0.8, abs=0.01)
    assert t[np.argmin(sep)] == pytest.approx(5.0, abs=0.1)
    s = metrics.summarise(f)
    assert s["min_separation_m"] == pytest.approx(0.8, abs=0.01)
    assert s["separation_below_limit_s"] > 0
