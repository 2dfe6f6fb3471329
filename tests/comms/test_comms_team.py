"""TeamComms over real UDP sockets on 127.0.0.1 (no relay): exchange, convergence, budget,
liveness, incomplete blobs."""

from __future__ import annotations

import numpy as np
from comms_helpers import TICK_NS, fly, states, step

from fp_flight.comms import CommsConfig, PeerKind, PeerStatus
from fp_flight.fp.merge import ViewpointSet


def _status(i: int) -> PeerStatus:
    return PeerStatus(position=np.array([i, 2.0 * i, 1.5]), velocity=np.array([0.5, 0, 0]),
                      yaw_deg=10.0 * i, phase="ready", target=np.array([5.0, i, 1.5]))


def test_three_drones_exchange_status_targets_viewpoints_and_converge(make_team):
    clock, team = make_team(3)
    rng = np.random.default_rng(1)
    for i, c in enumerate(team):
        c.set_status(_status(i))
        fly(c.map, rng, np.array([6.0 * i, 0.0, 1.5]))
    got = step(clock, team, 2)
    for i, c in enumerate(team):
        vs = ViewpointSet(rng.uniform(0, 10, (5, 3)), rng.uniform(-3, 3, 5),
                          rng.uniform(0, 50, 5), np.full(5, i))
        c.send_viewpoints(vs)
        c.send_target(np.array([1.0 + i, 2.0, 1.5]), 45.0)
    for _ in range(40):  # 2 s: keep mapping while exchanging
        for i, c in enumerate(team):
            if clock.now_ns() < 1_000_000_000:
                fly(c.map, rng, np.array([6.0 * i + 0.1 * clock.now_ns() / 1e8, 1.0, 1.5]),
                    300)
        for i, g in enumerate(step(clock, team)):
            got[i].extend(g)
    for i, c in enumerate(team):
        kinds = {(m.sender, m.kind) for m in got[i]}
        others = [j for j in range(3) if j != i]
        for j in others:
            for k in (PeerKind.JOINED, PeerKind.STATUS, PeerKind.TARGET, PeerKind.VIEWPOINTS,
                      PeerKind.DELTA):
                assert (j, k) in kinds, (i, j, k)
            st = c.peers[j].status
            np.testing.assert_allclose(st.position, [j, 2.0 * j, 1.5])
            assert st.phase == "ready" and st.yaw_deg == 10.0 * j
            np.testing.assert_allclose(c.peers[j].target.position, [1.0 + j, 2.0, 1.5])
            assert c.peers[j].viewpoints.source.tolist() == [j] * 5
            assert c.peers[j].have == team[j].map.version  # everything of j acknowledged
            assert c.peers[j].acked == c.map.version
        assert sorted(c.map.sources) == [0, 1, 2]
        assert not c.dropped(), c.dropped()
    ref = states(team[0].map)
    assert (ref > 0).sum() > 1000
    for c in team[1:]:
        np.testing.assert_array_equal(states(c.map), ref)
    log = team[0].log_records()
    assert {r["peer"] for r in log} == {"uav1", "uav2"}
    assert all(r["bytes_tx"] > 0 and r["packets_rx"] > 0 and r["dropped"] == 0 for r in log)


def test_budget_is_honoured_when_a_big_map_waits(make_team):
    budget = 20_000.0
    clock, (a, b) = make_team(2, budget=budget)
    rng = np.random.default_rng(2)
    for k in range(12):  # a map far bigger than 5 s of budget
        fly(a.map, rng, np.array([2.0 * k - 10, 0.0, 1.5]), 2000)
    for c in (a, b):
        c.set_status(_status(0))
    samples = []
    for _ in range(100):  # 5 s
        step(clock, [a, b])
        samples.append((clock.now_ns(), sum(s.bytes_tx for s in a.stats())))
    t_s = (samples[-1][0] - samples[0][0]) / 1e9
    sent = samples[-1][1] - samples[0][1]
    rate = sent / t_s
    assert 0.8 * budget < rate <= budget * 1.05 + a.bucket.depth / t_s, rate
    # over any 1 s window, at most the budget plus one bucket depth
    for (t0, b0), (t1, b1) in zip(samples, samples[20:], strict=False):
        assert b1 - b0 <= budget * (t1 - t0) / 1e9 + a.bucket.depth + 1500
    assert 0 in b.map.sources  # parts merge as they arrive


def test_lost_peer_is_reported_and_comes_back(make_team):
    cfg = CommsConfig(lost_after_s=1.0)
    clock, (a, b) = make_team(2, config=cfg)
    for c in (a, b):
        c.set_status(_status(0))
    step(clock, [a, b], 4)
    assert a.peers[1].alive
    events = []
    for _ in range(30):  # b silent for 1.5 s
        clock.advance(TICK_NS)
        events += a.poll()
    assert [(m.sender, m.kind) for m in events] == [(1, PeerKind.LOST)]
    assert a.lost_peers() == [1]
    got = step(clock, [a, b], 3)
    assert (1, PeerKind.BACK) in [(m.sender, m.kind) for m in got[0]]
    assert a.lost_peers() == []
