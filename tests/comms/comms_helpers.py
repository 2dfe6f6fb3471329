"""Helpers of the comms tests: synthetic scans, map states, stepping a team of links."""

from __future__ import annotations

import numpy as np

from fp_flight.clock import ManualClock
from fp_flight.comms import TeamComms, seal
from fp_flight.perception.voxel_map import VoxelMap

KEY = b"team-key-for-tests"
TICK_NS = 50_000_000
BOUNDS = (np.array([-12.0, -12.0, -2.0]), np.array([24.0, 12.0, 6.0]))


def scan_points(rng: np.random.Generator, center: np.ndarray, n: int = 1500) -> np.ndarray:
    """Returns of a sphere of rays 2..6 m around ``center`` (world m)."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return center + d * rng.uniform(2.0, 6.0, (n, 1))


def fly(m: VoxelMap, rng: np.random.Generator, center: np.ndarray, n: int = 1500) -> None:
    m.integrate(center, scan_points(rng, center, n), 10.0)


def states(m: VoxelMap) -> np.ndarray:
    return m.dense(*BOUNDS)[1]


def step(clock: ManualClock, team: list[TeamComms], ticks: int = 1) -> list[list]:
    """Advance the clock ``ticks`` times, polling every link each tick; messages per link."""
    got: list[list] = [[] for _ in team]
    for _ in range(ticks):
        clock.advance(TICK_NS)
        for i, c in enumerate(team):
            got[i].extend(c.poll())
    return got


def sealed_as(link: TeamComms, type_: int, seq: int, stamp_ns: int, payload: bytes) -> bytes:
    """A datagram sealed with the team key as ``link`` would (its id and boot), with the
    given sequence number and stamp: what an insider speaking for that drone sends."""
    return seal(KEY, type_, link.id, seq, stamp_ns, payload, boot=link.endpoint.boot)
