"""Three drones through the emulator's radio relay (real sockets): the range limit cuts
links, a drone that comes back into range catches up on what it missed, and a lossy
lockstep run is repeatable for a seed."""

from __future__ import annotations

import numpy as np
from comms_helpers import BOUNDS, KEY, TICK_NS, fly, states

from emulator.radio import RadioModel, RadioRelay
from fp_flight.clock import ManualClock
from fp_flight.comms import CommsConfig, PeerKind, PeerStatus, TeamComms
from fp_flight.perception.voxel_map import VoxelMap

FAR = np.array([40.0, 0.0, 1.5])
NEAR = np.array([7.0, 2.0, 1.5])


def _run(loss: float, seed: int) -> dict:
    clock = ManualClock()
    cfg = CommsConfig(lost_after_s=1.0, ack_timeout_s=0.5)
    relay = RadioRelay(range(3), RadioModel(range_m=10.0, loss=loss, latency_s=0.005,
                                            bandwidth=500_000.0, seed=seed))
    team = [TeamComms(i, KEY, ("127.0.0.1", 0), relay.peers_of(i), clock, 300_000.0,
                      VoxelMap(0.2, BOUNDS, source_id=i), cfg) for i in range(3)]
    for i, c in enumerate(team):
        relay.set_endpoint(i, c.address)
    pos = {0: np.array([0.0, 0.0, 1.5]), 1: np.array([5.0, 0.0, 1.5]), 2: FAR.copy()}
    rng = np.random.default_rng(seed)
    events: list[list] = [[] for _ in team]
    trace: dict = {}

    def run(seconds: float, mapping: tuple[int, ...] = (0, 1, 2)) -> None:
        for t in range(int(seconds * 1e9 / TICK_NS)):
            clock.advance(TICK_NS)
            for i, c in enumerate(team):
                if i in mapping and t % 4 == 0:
                    fly(c.map, rng, pos[i] + rng.uniform(-1, 1, 3), 400)
                c.set_status(PeerStatus(position=pos[i]))
                events[i].extend((clock.now_ns(), m.sender, m.kind) for m in c.poll())
            relay.step(clock.now_ns(), pos)

    try:
        run(2.0)  # 2 is out of range of both
        run(1.0, mapping=())  # let deltas in flight land
        trace["apart"] = [states(c.map).copy() for c in team]
        trace["sources_apart"] = [c.map.sources for c in team]
        trace["heard_2"] = [any(s == 2 for _, s, _ in events[i]) for i in (0, 1)]
        pos[2] = NEAR.copy()
        run(2.0, mapping=(0, 1))  # 2 comes into range and catches up
        run(1.0, mapping=())
        trace["together"] = [states(c.map).copy() for c in team]
        pos[2] = FAR.copy()
        run(1.5, mapping=(0,))  # 2 leaves; 0 keeps mapping what 2 misses
        trace["left"] = [states(c.map).copy() for c in team]
        pos[2] = NEAR.copy()
        run(3.0, mapping=())
        trace["back"] = [states(c.map).copy() for c in team]
        trace["events"] = events
        trace["dropped"] = relay.dropped()
        trace["bytes"] = [[(s.peer, s.bytes_tx, s.bytes_rx) for s in c.stats()] for c in team]
        trace["comms_dropped"] = [c.dropped() for c in team]
        trace["repaired"] = sum(c.repaired_parts for c in team)
    finally:
        for c in team:
            c.close()
        relay.close()
    return trace


def test_range_limit_and_catch_up_through_the_relay():
    tr = _run(loss=0.0, seed=1)
    a0, a1, a2 = tr["apart"]
    np.testing.assert_array_equal(a0, a1)  # 0 and 1 in range: converged
    assert not np.array_equal(a0, a2)
    assert tr["sources_apart"][2] == [2] and tr["heard_2"] == [False, False]
    assert tr["dropped"]["out_of_range"] > 0
    t0, t1, t2 = tr["together"]
    np.testing.assert_array_equal(t0, t1)
    np.testing.assert_array_equal(t0, t2)  # 2 caught up on everything it missed
    l0, _, l2 = tr["left"]
    assert not np.array_equal(l0, l2)  # 0 mapped on while 2 was away
    b0, b1, b2 = tr["back"]
    np.testing.assert_array_equal(b0, b1)
    np.testing.assert_array_equal(b0, b2)
    kinds0 = [(s, k) for _, s, k in tr["events"][0] if k in
              (PeerKind.JOINED, PeerKind.LOST, PeerKind.BACK)]
    assert kinds0 == [(1, PeerKind.JOINED), (2, PeerKind.JOINED), (2, PeerKind.LOST),
                      (2, PeerKind.BACK)]
    # only parts cut short when 2 flew out of range mid-delta
    assert all(set(d) <= {"incomplete"} for d in tr["comms_dropped"]), tr["comms_dropped"]


def test_lossy_lockstep_run_converges_and_repeats_for_a_seed():
    one = _run(loss=0.15, seed=3)
    two = _run(loss=0.15, seed=3)
    assert one["dropped"]["lost"] > 50
    assert one["repaired"] > 0  # lost parts were sent again, not whole deltas
    b0, b1, b2 = one["back"]
    np.testing.assert_array_equal(b0, b1)
    np.testing.assert_array_equal(b0, b2)
    assert one["dropped"] == two["dropped"]
    assert one["bytes"] == two["bytes"]
    for k in ("apart", "together", "left", "back"):
        for x, y in zip(one[k], two[k], strict=True):
            np.testing.assert_array_equal(x, y)


def test_layers_are_relayed_along_a_chain_out_of_direct_range():
    clock = ManualClock()
    relay = RadioRelay(range(3), RadioModel(range_m=10.0, latency_s=0.005, seed=0))
    team = [TeamComms(i, KEY, ("127.0.0.1", 0), relay.peers_of(i), clock, 300_000.0,
                      VoxelMap(0.2, BOUNDS, source_id=i)) for i in range(3)]
    try:
        for i, c in enumerate(team):
            relay.set_endpoint(i, c.address)
        pos = {0: np.array([0.0, 0, 1.5]), 1: np.array([8.0, 0, 1.5]),
               2: np.array([16.0, 0, 1.5])}
        rng = np.random.default_rng(5)
        fly(team[0].map, rng, pos[0])
        fly(team[2].map, rng, pos[2])
        heard = [set() for _ in team]
        for _ in range(80):
            clock.advance(TICK_NS)
            for i, c in enumerate(team):
                c.set_status(PeerStatus(position=pos[i]))
                heard[i] |= {m.sender for m in c.poll()}
            relay.step(clock.now_ns(), pos)
        assert heard == [{1}, {0, 2}, {1}]  # 0 and 2 never hear each other
        assert 2 in team[0].map.sources and 0 in team[2].map.sources  # relayed by 1
        ref = states(team[0].map)
        for c in team[1:]:
            np.testing.assert_array_equal(states(c.map), ref)
    finally:
        for c in team:
            c.close()
        relay.close()


def test_real_time_through_a_relay_thread():
    import time

    from emulator.clock import ScaledWallClock
    from emulator.radio import RelayThread
    from fp_flight.clock import MonotonicClock

    clock = MonotonicClock()
    relay = RadioRelay(range(2), RadioModel(range_m=20.0, latency_s=0.01))
    team = [TeamComms(i, KEY, ("127.0.0.1", 0), relay.peers_of(i), clock, 500_000.0,
                      VoxelMap(0.2, BOUNDS, source_id=i)) for i in range(2)]
    try:
        for i, c in enumerate(team):
            relay.set_endpoint(i, c.address)
            c.set_status(PeerStatus(position=np.zeros(3)))
        fly(team[0].map, np.random.default_rng(0), np.zeros(3))
        pos = {0: np.zeros(3), 1: np.array([5.0, 0, 0])}
        with RelayThread(relay, ScaledWallClock(), lambda: pos) as th:
            deadline = time.monotonic() + 10.0
            while team[1].peers.get(0) is None or team[1].peers[0].have < team[0].map.version:
                assert time.monotonic() < deadline
                for c in team:
                    c.poll()
                time.sleep(0.01)
        assert th.error is None
        np.testing.assert_array_equal(states(team[0].map), states(team[1].map))
    finally:
        for c in team:
            c.close()
        relay.close()
